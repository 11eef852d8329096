"""companion.control.OthersScreen: the UAVs it leaves out change no control step.

A companion hears every UAV of the swarm (its graph neighbours directly, the others from
the swarm picture), and the law's separation keeping looks at all of them; the screen
leaves out those too far to open a zone, before their kinematics are built. These tests
hold the step on what it selects equal, bit for bit, to the step on every state predicted
the plain way (this file's own: every state, each predicted at its velocity), over drawn
swarms, laws and settings, and check that the bound is the zone's own
(a UAV just inside it is kept, one just outside is not), so the screen cannot be loose or
wrong without failing here.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import pytest

from companion.control import (
    ControlParams,
    ControlSettings,
    Law,
    NeighbourKinematics,
    OthersScreen,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    preset,
)

Vec3 = tuple[float, float, float]
NOW = 100.0


@dataclass(frozen=True)
class Heard:
    position: Vec3
    velocity: Vec3
    stamp: float = NOW


def every_one(heard: dict[int, Heard], slots: dict[int, int], beyond: int,
              now: float) -> list[NeighbourKinematics]:
    """Every state predicted to ``now`` at its velocity, unscreened."""
    out = []
    for uav, h in heard.items():
        dt = max(0.0, now - h.stamp)
        p, v = h.position, h.velocity
        out.append(NeighbourKinematics(slots.get(uav, beyond + uav),
                                       (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt), v))
    return out


def needed(screen: OthersScreen, slot: int, position: Vec3, velocity: Vec3) -> bool:
    return bool(screen.select({1: Heard(position, velocity)}, {1: slot}, 0, NOW))


def _vec(rng: random.Random, scale: float) -> Vec3:
    return (rng.uniform(-scale, scale), rng.uniform(-scale, scale), rng.uniform(-scale, scale))


def _draw(rng: random.Random) -> tuple[UavKinematics, dict[int, Heard], dict[int, int], int,
                                        SlotGeometry, TargetPrediction, ControlParams]:
    m = rng.randint(2, 48)
    offsets = tuple(_vec(rng, 60.0) for _ in range(m))
    slot = rng.randrange(m)
    graph = frozenset(rng.sample(range(m), rng.randint(0, min(m, 6))))
    geometry = SlotGeometry(slot=slot, is_leader=rng.random() < 0.2, offsets=offsets,
                            neighbours=graph)
    settings = ControlSettings(
        law=rng.choice(list(Law)), separation=rng.random() < 0.85,
        limits=rng.random() < 0.8, assembly=rng.random() < 0.5,
        separation_reaction_s=rng.choice([0.0, 0.3, 1.0]),
        separation_buffer_m=rng.choice([0.0, 0.5, 2.0]),
    )
    params = ControlParams.from_settings(settings)
    own = UavKinematics(position=_vec(rng, 60.0), velocity=_vec(rng, 6.0))
    uavs = list(range(m + rng.randint(0, 4)))  # past m: UAVs outside the plan
    rng.shuffle(uavs)
    slots = {uav: j for j, uav in enumerate(uavs[:m])}  # one of them may be our own slot's
    heard = {}
    for uav in uavs:
        if rng.random() < 0.3:  # crowd our UAV: many inside or about their zones
            position = tuple(a + b for a, b in zip(own.position, _vec(rng, 12.0), strict=True))
        else:
            position = _vec(rng, 70.0)
        velocity = _vec(rng, 6.0)
        if rng.random() < 0.03:
            position = (math.nan, 0.0, 0.0) if rng.random() < 0.5 else (0.0, math.inf, 0.0)
        heard[uav] = Heard(position, velocity, NOW - rng.choice([0.0, 0.0, 0.05, 0.4, -0.1]))
    target = TargetPrediction(_vec(rng, 5.0), _vec(rng, 2.0))
    return own, heard, slots, len(uavs) + 1, geometry, target, params


def test_the_step_is_the_same_without_the_uavs_it_leaves_out() -> None:
    rng = random.Random(11)
    left_out = kept = 0
    for _ in range(3000):
        own, heard, slots, beyond, geometry, target, params = _draw(rng)
        screen = OthersScreen(own, geometry, params)
        selected = screen.select(heard, slots, beyond, NOW)
        everyone = every_one(heard, slots, beyond, NOW)
        left_out += len(everyone) - len(selected)
        kept += len(selected)
        assert control_step(own, selected, geometry, target, 0.02, params) == control_step(
            own, everyone, geometry, target, 0.02, params)
        # what it keeps, it keeps as predicted, in the order heard (repr: NaN != NaN)
        shown = [repr(n) for n in everyone]
        order = [shown.index(repr(n)) for n in selected]
        assert order == sorted(order)
    assert left_out > 2 * kept  # most of a spread-out swarm is out of reach: not vacuous


@pytest.mark.parametrize("reaction_s", [0.0, 0.3])
def test_the_bound_is_the_zone_at_the_closing_speed(reaction_s: float) -> None:
    """Head-on, all of the relative velocity closes: the zone is the bound itself, so a UAV
    1 mm inside it is kept (and pushes), 1 mm outside is left out (and would not)."""
    settings = ControlSettings(separation_reaction_s=reaction_s)
    params = ControlParams.from_settings(settings)
    geometry = SlotGeometry(slot=0, is_leader=True, offsets=((0.0, 0.0, 0.0),) * 3,
                            neighbours=frozenset())
    own = UavKinematics(position=(0.0, 0.0, 10.0), velocity=(2.0, 0.0, 0.0))
    target = TargetPrediction((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    w = 2.0 + 3.0  # it comes at 3 m/s the other way
    zone = params.zone_base + w * params.reaction_s + w * w / (2.0 * params.a_brake)
    alone = control_step(own, [], geometry, target, 0.02, params)
    screen = OthersScreen(own, geometry, params)
    for r, inside in ((zone - 1e-3, True), (zone + 1e-3, False)):
        other = NeighbourKinematics(slot=1, position=(r, 0.0, 10.0), velocity=(-3.0, 0.0, 0.0))
        assert needed(screen, other.slot, other.position, other.velocity) is inside
        step = control_step(own, [other], geometry, target, 0.02, params)
        assert (step != alone) is inside


def test_graph_neighbours_and_broken_states_are_always_kept() -> None:
    params = ControlParams.from_settings(preset("default"))
    geometry = SlotGeometry(slot=0, is_leader=False, offsets=((0.0, 0.0, 0.0),) * 3,
                            neighbours=frozenset({1}))
    own = UavKinematics(position=(0.0, 0.0, 10.0), velocity=(0.0, 0.0, 0.0))
    screen = OthersScreen(own, geometry, params)
    far, still = (900.0, 0.0, 10.0), (0.0, 0.0, 0.0)
    assert needed(screen, 1, far, still)  # the formation sum needs it wherever it is
    assert not needed(screen, 2, far, still)
    assert not needed(screen, 0, (0.5, 0.0, 10.0), still)  # our own slot: the law skips it
    assert needed(screen, 2, (math.nan, 0.0, 10.0), still)  # the law drops it, and says so
    assert needed(screen, 2, far, (0.0, math.inf, 0.0))
    no_separation = ControlParams.from_settings(preset("paper"))
    assert not no_separation.separation
    quiet = OthersScreen(own, geometry, no_separation)
    assert not needed(quiet, 2, (0.1, 0.0, 10.0), still)  # nothing but the formation then
    assert needed(quiet, 1, far, still)
