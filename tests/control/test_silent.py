"""A UAV that went silent stays in the others' separation keeping, as an obstacle over the
places it can be (companion.control.silent): before, its last state left the separation
keeping with the neighbour-stale threshold, and a UAV flew through where it hovered."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import ControlParams, NeighbourKinematics, OthersScreen, control_step
from companion.control.silent import silent_obstacles, stop_segment
from companion.control.types import TargetPrediction, UavKinematics
from companion.inputs import slot_geometry
from companion.settings import COMPANION_CONTROL
from companion.testing import make_plan
from protocol.messages import UavState

PARAMS = ControlParams.from_settings(COMPANION_CONTROL)
STILL = TargetPrediction((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def state(uav: int, p: tuple[float, float, float], v: tuple[float, float, float],
          stamp: float) -> UavState:
    return UavState(uav_id=uav, position=p, velocity=v, yaw=0.0, stamp=stamp)


@pytest.mark.parametrize("v", [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (-1.2, 2.0, 0.4)])
def test_the_segment_ends_where_coasting_then_braking_stops(v: tuple[float, ...]) -> None:
    """Against the motion integrated: the last velocity for the timeout, then braking at
    a_brake along it until at rest."""
    coast, a = 1.0, 3.0
    start, end = stop_segment(state(1, (1.0, 2.0, 5.0), v, 0.0), coast, a)
    p, vel, dt = np.array([1.0, 2.0, 5.0]), np.array(v, dtype=float), 1e-4
    p += vel * coast
    speed = float(np.linalg.norm(vel))
    direction = vel / speed if speed > 0.0 else vel
    while speed > 0.0:
        new = max(0.0, speed - a * dt)
        p += direction * 0.5 * (speed + new) * dt
        speed = new
    assert start == (1.0, 2.0, 5.0)
    assert np.allclose(end, p, atol=1e-3), (end, p)


def test_only_the_silent_become_obstacles_past_the_plans_slots() -> None:
    now, stale = 100.0, 0.5
    heard = {
        0: state(0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), now - 9.0),  # our own
        1: state(1, (5.0, 0.0, 5.0), (0.0, 0.0, 0.0), now - 0.2),  # fresh, flown with
        2: state(2, (9.0, 0.0, 5.0), (2.0, 0.0, 0.0), now - 3.0),  # silent, was moving
        3: state(3, (0.0, 9.0, 5.0), (0.0, 0.0, 0.0), now - stale),  # just not yet stale
        4: state(4, (0.0, -9.0, 5.0), (0.0, 0.0, 0.0), now - 60.0),  # long silent, hovering
    }
    out = silent_obstacles(heard, {1}, 0, 6, now, stale, coast_s=1.0, a_brake=2.0)
    assert [o.slot for o in out] == [6 + 2, 6 + 4]
    two, four = out
    # 2 coasts 2 m and brakes 1 m: on x from 9 to 12, centred at 10.5, 1.5 m either way
    assert two.position == pytest.approx((10.5, 0.0, 5.0)) and two.clearance == pytest.approx(1.5)
    assert two.velocity == (0.0, 0.0, 0.0)
    assert four.position == (0.0, -9.0, 5.0) and four.clearance == 0.0


def test_a_state_of_no_finite_place_says_nothing() -> None:
    bad = UavState.model_construct(uav_id=2, position=(math.nan, 0.0, 5.0),
                                   velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=0.0)
    assert silent_obstacles({2: bad}, set(), 0, 3, 10.0, 0.5, 1.0, 3.0) == []


def test_clearance_widens_the_zone_by_exactly_its_length() -> None:
    """The same step from an obstacle at ``r`` with clearance ``c`` as from one at ``r -
    c`` without: the zone is measured from farther out, nothing else changes."""
    plan = make_plan([(0.0, 0.0, 5.0), (20.0, 0.0, 5.0)], [0, 1])
    geometry = slot_geometry(plan, 1)
    assert geometry is not None
    own = UavKinematics(position=(10.0, 0.0, 5.0), velocity=(1.5, 0.3, 0.0))
    rng = np.random.default_rng(4)
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        c, r = rng.uniform(0.0, 3.0), rng.uniform(0.5, 8.0)
        far = tuple(float(x) for x in np.asarray(own.position) + n * (r + c))
        near = tuple(float(x) for x in np.asarray(own.position) + n * r)
        wide = control_step(own, [NeighbourKinematics(9, far, (0.0, 0.0, 0.0), c)],
                            geometry, STILL, 0.02, PARAMS)
        plain = control_step(own, [NeighbourKinematics(9, near, (0.0, 0.0, 0.0))],
                             geometry, STILL, 0.02, PARAMS)
        assert wide.velocity == pytest.approx(plain.velocity, abs=1e-9)


def fly_past(silent_state: UavState, keep_clear: bool, seconds: float = 12.0) -> float:
    """UAV 1 flies from x = 0 to its slot at x = 16 while UAV 7, last heard at ``silent_state``,
    is really where its stop segment ends; the closest it comes to UAV 7, m. The vehicle
    flies the setpoint with a first-order lag (PX4's velocity loop) at 50 Hz."""
    plan = make_plan([(-30.0, 0.0, 5.0), (16.0, 0.0, 5.0)], [0, 1])
    geometry = slot_geometry(plan, 1)
    assert geometry is not None
    _, truly = stop_segment(silent_state, 1.0, PARAMS.a_brake)
    p, v = np.array([0.0, 0.2, 5.0]), np.zeros(3)
    dt, lag, closest = 0.02, 0.15, math.inf
    t = silent_state.stamp + 2.0
    for _ in range(int(seconds / dt)):
        others = silent_obstacles({7: silent_state}, set(), 1, 2, t, 0.5, 1.0, PARAMS.a_brake)
        sp = control_step(UavKinematics(tuple(p), tuple(v)),
                          others if keep_clear else [], geometry, STILL, dt, PARAMS)
        v += (np.asarray(sp.velocity) - v) * (dt / lag)
        p += v * dt
        t += dt
        closest = min(closest, float(np.linalg.norm(p - np.asarray(truly))))
    assert abs(p[0] - 16.0) < 0.5, p  # it got to its slot all the same
    return closest


@pytest.mark.parametrize("v", [(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (-1.0, 0.0, 0.0)])
def test_a_uav_flying_past_a_silent_one_keeps_d_sep(v: tuple[float, float, float]) -> None:
    last = state(7, (7.0, 0.0, 5.0), v, 50.0)
    assert fly_past(last, keep_clear=False) < 1.0  # as before: straight through it
    assert fly_past(last, keep_clear=True) >= COMPANION_CONTROL.d_sep_m


def test_the_screen_leaves_out_only_silent_uavs_that_change_no_step() -> None:
    """``OthersScreen.keeps_still``: the step on the obstacles it keeps equals, bit for bit,
    the step on all of them (drawn swarms of silent UAVs about a moving UAV), and its bound
    is the zone's own: an obstacle 1 mm inside its reach is kept and changes the step, one
    1 mm outside is left out."""
    plan = make_plan([(0.0, 0.0, 5.0), (20.0, 0.0, 5.0)], [0, 1])
    geometry = slot_geometry(plan, 1)
    assert geometry is not None
    rng = np.random.default_rng(12)
    kept_some = left_some = 0
    for _ in range(1000):
        own = UavKinematics(tuple(rng.uniform(-5, 5, 3)), tuple(rng.uniform(-4, 4, 3)))
        screen = OthersScreen(own, geometry, PARAMS)
        obstacles = [NeighbourKinematics(2 + k, tuple(np.asarray(own.position)
                                                      + rng.uniform(-12, 12, 3)),
                                         (0.0, 0.0, 0.0), float(rng.uniform(0, 3)))
                     for k in range(6)]
        kept = [o for o in obstacles if screen.keeps_still(o.position, o.clearance)]
        kept_some += len(kept)
        left_some += len(obstacles) - len(kept)
        every = control_step(own, obstacles, geometry, STILL, 0.02, PARAMS)
        some = control_step(own, kept, geometry, STILL, 0.02, PARAMS)
        assert some == every
    assert kept_some > 100 and left_some > 100  # both sides drawn

    own = UavKinematics((0.0, 0.0, 5.0), (2.0, 0.0, 0.0))
    screen = OthersScreen(own, geometry, PARAMS)
    w, c = 2.0, 1.0
    reach = PARAMS.zone_base + c + w * PARAMS.reaction_s + w * w / (2 * PARAMS.a_brake)
    alone = control_step(own, [], geometry, STILL, 0.02, PARAMS)
    inside = NeighbourKinematics(9, (reach - 1e-3, 0.0, 5.0), (0.0, 0.0, 0.0), c)
    outside = NeighbourKinematics(9, (reach + 1e-3, 0.0, 5.0), (0.0, 0.0, 0.0), c)
    assert screen.keeps_still(inside.position, c)
    assert control_step(own, [inside], geometry, STILL, 0.02, PARAMS) != alone
    assert not screen.keeps_still(outside.position, c)
