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
    ScreenMemory,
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


# ---- the memory: the far UAVs skipped between two full screens ---------------------------


def _fly(rng: random.Random, ticks: int, picture_every: int) -> tuple[int, int, int]:
    """One UAV flown for ``ticks`` at 50 Hz through a drawn swarm: its velocity turned at up
    to 3 m/s^2 (now and then a jump, as a new fix can bring), the graph neighbours' states
    new every tick, the others' every ``picture_every`` ticks (the swarm picture) as new
    objects, now and then one leaving (stale) or coming back, or a broken state. Every tick
    the memory's selection must equal the plain one; returns (reused ticks, full ticks,
    ticks on which a UAV came into reach, though its state was the same object as the tick
    before)."""
    own, heard, slots, beyond, geometry, _, params = _draw(rng)
    memory = ScreenMemory()
    p, v = own.position, own.velocity
    truth = {uav: (h.position, h.velocity) for uav, h in heard.items()}
    now, dt = NOW, 0.02
    entered, kept_before, before = 0, set[int](), dict(heard)
    for tick in range(ticks):
        now += dt
        jump = rng.random() < 0.01
        a = _vec(rng, 40.0 if jump else 3.0)
        v = (v[0] + a[0] * dt, v[1] + a[1] * dt, v[2] + a[2] * dt)
        p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
        for uav, (q, u) in truth.items():
            truth[uav] = ((q[0] + u[0] * dt, q[1] + u[1] * dt, q[2] + u[2] * dt), u)
        for uav, (q, u) in truth.items():
            if slots.get(uav) in geometry.neighbours or tick % picture_every == 0:
                heard[uav] = Heard(q, u, now - rng.choice([0.0, 0.01, 0.03]))
        if rng.random() < 0.02 and heard:  # one goes stale, and leaves what is heard
            heard.pop(rng.choice(list(heard)))
        if rng.random() < 0.02:  # one comes back (or a stranger appears)
            uav = rng.randrange(beyond + 2)
            truth.setdefault(uav, (_vec(rng, 30.0), _vec(rng, 5.0)))
            heard[uav] = Heard(*truth[uav], now)
        if rng.random() < 0.005 and heard:
            heard[rng.choice(list(heard))] = Heard((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), now)
        screen = OthersScreen(UavKinematics(p, v), geometry, params)
        remembered = screen.select(heard, slots, beyond, now, memory)
        plain = screen.select(heard, slots, beyond, now)
        assert [repr(n) for n in remembered] == [repr(n) for n in plain], tick
        kept = {uav for uav in heard if any(n.slot == slots.get(uav, beyond + uav)
                                             for n in plain)}
        entered += any(heard[uav] is before.get(uav) for uav in kept - kept_before)
        kept_before, before = kept, dict(heard)
    return memory.reused, memory.full, entered


def test_the_memory_selects_what_a_full_screen_would_every_tick() -> None:
    rng = random.Random(5)
    reused = full = entered = 0
    for _ in range(120):
        r, f, e = _fly(rng, 150, picture_every=5)
        reused, full, entered = reused + r, full + f, entered + e
    assert reused > full  # the memory is used, most ticks: not vacuous
    assert entered > 50  # and UAVs came into reach by motion alone, which the bound must see


@pytest.mark.parametrize(("own_speed", "its_speed"), [(5.0, 0.0), (0.0, 5.0), (2.0, 3.0)])
def test_the_memory_screens_again_before_a_uav_can_come_into_reach(
        own_speed: float, its_speed: float) -> None:
    """Head-on at 5 m/s toward a UAV that starts outside its zone, whose state never changes
    (this UAV flies at it, or it is predicted from its one state to come this way, or both),
    the tick it comes into the zone it is kept: the memory's bound ran out first."""
    params = ControlParams.from_settings(preset("default"))
    geometry = SlotGeometry(slot=0, is_leader=True, offsets=((0.0, 0.0, 0.0),) * 3,
                            neighbours=frozenset())
    heard, slots = {7: Heard((30.0, 0.0, 10.0), (-its_speed, 0.0, 0.0))}, {7: 1}
    memory = ScreenMemory()
    gap, first, tick = 30.0, None, 0
    while first is None or tick < first + 3:
        now = NOW + 0.02 * tick
        own = UavKinematics((own_speed * 0.02 * tick, 0.0, 10.0), (own_speed, 0.0, 0.0))
        screen = OthersScreen(own, geometry, params)
        remembered = screen.select(heard, slots, 5, now, memory)
        assert remembered == screen.select(heard, slots, 5, now)
        if remembered and first is None:
            first = tick
        tick += 1
    w = own_speed + its_speed
    zone = params.zone_base + w * params.reaction_s + w * w / (2.0 * params.a_brake)
    assert first is not None and gap - 0.1 * first <= zone < gap - 0.1 * (first - 1)
    assert memory.reused > 2 * memory.full  # and skipped it on most ticks before
    # from then on it is kept, every tick (it is in reach): nothing is skipped
