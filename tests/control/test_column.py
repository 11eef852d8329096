"""A companion lands straight down only when no UAV it has heard is below it in its column
(companion.control.column): the operator's land, an abort and the failsafes' land reach the
companions without the ground's landing formation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.control.column import clear_column, landing_blockers, return_blockers
from companion.control.silent import stop_segment
from gcs.landing import clear_places, stacked_holds
from protocol.messages import UavState

ACROSS, STALE, COAST, BRAKE = 2.0, 0.5, 1.0, 3.0
NOW = 1000.0


def state(uav: int, p: tuple[float, float, float],
          v: tuple[float, float, float] = (0.0, 0.0, 0.0), age: float = 0.0) -> UavState:
    return UavState(uav_id=uav, position=p, velocity=v, yaw=0.0, stamp=NOW - age)


@dataclass(frozen=True)
class Heard:  # a state the wire would not let through (it checks finiteness)
    uav_id: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stamp: float = NOW


def blockers(own: int, p: tuple[float, float, float], *heard: UavState | Heard) -> list[int]:
    found = landing_blockers(own, p, {s.uav_id: s for s in heard}, NOW, ACROSS, STALE,
                             COAST, BRAKE)
    return [b.uav_id for b in found]


def test_a_uav_over_a_landed_one_is_blocked_and_told_by_how_much() -> None:
    found = landing_blockers(22, (0.3, 0.4, 6.0), {13: state(13, (0.0, 0.0, 0.0))}, NOW,
                             ACROSS, STALE, COAST, BRAKE)
    assert len(found) == 1
    assert found[0].uav_id == 13
    assert math.isclose(found[0].across_m, 0.5) and math.isclose(found[0].below_m, 6.0)
    assert found[0].describe() == "UAV 13 0.5 m across and 6.0 m below"


def test_only_below_and_closer_than_the_bound_across() -> None:
    me = (0.0, 0.0, 5.0)
    assert blockers(1, me, state(2, (ACROSS, 0.0, 2.0))) == []  # exactly at the bound
    assert blockers(1, me, state(2, (ACROSS - 1e-3, 0.0, 2.0))) == [2]
    assert blockers(1, me, state(2, (0.0, 0.0, 8.0))) == []  # above: it is the one blocked
    assert blockers(1, me, state(1, (0.0, 0.0, 0.0))) == []  # its own state
    assert blockers(1, me, Heard(2, (math.nan, 0.0, 0.0))) == []  # says nothing of where


def test_of_a_pair_at_one_height_exactly_one_holds() -> None:
    """Each decides alone, from the other's state: the lower id lands, the higher holds."""
    a, b = (0.0, 0.0, 5.0), (1.0, 0.0, 5.0)
    assert blockers(3, a, state(4, b)) == []
    assert blockers(4, b, state(3, a)) == [3]


def test_a_silent_uav_counts_with_every_place_it_can_be() -> None:
    """Heard 1 s ago 6 m away, flying toward this column at 4 m/s: fresh it would not
    block, but its stop segment (coast, then brake) crosses the column."""
    me, there, toward = (0.0, 0.0, 8.0), (6.0, 0.0, 3.0), (-4.0, 0.0, 0.0)
    assert blockers(1, me, state(2, there, toward)) == []
    assert blockers(1, me, state(2, there, toward, age=1.0)) == [2]
    start, end = stop_segment(state(2, there, toward), COAST, BRAKE)
    assert end[0] < start[0] - (6.0 - ACROSS)  # the segment does reach into the column
    assert blockers(1, me, state(2, there, (4.0, 0.0, 0.0), age=1.0)) == []  # flying away


def test_nearest_across_first() -> None:
    found = landing_blockers(9, (0.0, 0.0, 9.0), {
        1: state(1, (1.5, 0.0, 0.0)), 2: state(2, (0.2, 0.0, 3.0)), 3: state(3, (0.0, 1.0, 6.0)),
    }, NOW, ACROSS, STALE, COAST, BRAKE)
    assert [b.uav_id for b in found] == [2, 3, 1]


_place = st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(1, 20))


@given(flying=st.lists(_place, min_size=1, max_size=12),
       landed=st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), max_size=4))
@settings(max_examples=200, deadline=None)
def test_the_uavs_that_hold_are_those_the_ground_would_hold(
        flying: list[tuple[float, float, float]], landed: list[tuple[float, float]]) -> None:
    """An independent implementation, the ground's :func:`gcs.landing.stacked_holds`, from
    the same positions: every UAV deciding alone holds exactly when the ground would hold
    it (the landed ones, ids after the flying ones, publish their state on the ground)."""
    up = {i: p for i, p in enumerate(flying)}
    down = {len(flying) + j: (x, y, 0.0) for j, (x, y) in enumerate(landed)}
    heard = {i: state(i, p) for i, p in {**up, **down}.items()}
    holds = sorted(i for i, p in up.items()
                   if landing_blockers(i, p, heard, NOW, ACROSS, STALE, COAST, BRAKE))
    assert holds == stacked_holds(up, down, ACROSS)
    # and the ones that land are apart across: none comes down on another
    go = [np.array(p[:2]) for i, p in up.items() if i not in holds]
    for k, a in enumerate(go):
        for b in go[k + 1:]:
            assert np.linalg.norm(a - b) >= ACROSS


CLEAR = 4.0


def test_a_held_uav_finds_the_nearest_column_clear_of_the_one_below() -> None:
    """The 48-UAV run's pair: UAV 13 landed, UAV 22 holding 0.11 m across and 2 m above.
    The place is at 22's own height, 4 m across from 13, and no farther from 22 than the
    first ring that clears it (radius 2 m steps: the second ring, 4 m, is the first)."""
    heard = {13: state(13, (0.11, 0.0, 0.0))}
    place = clear_column(22, (0.0, 0.0, 2.0), heard, NOW, CLEAR, STALE, COAST, BRAKE)
    assert place is not None and place[2] == 2.0
    assert math.hypot(place[0] - 0.11, place[1]) >= CLEAR
    assert math.hypot(place[0], place[1]) <= 2 * 0.5 * CLEAR + 1e-9


def test_the_place_is_clear_of_a_silent_uav_wherever_it_can_be() -> None:
    """A UAV silent for 2 s that flew east at 2 m/s counts along its whole stop segment
    (coast 1 s, then braking at 3 m/s^2: 2.67 m east of its last state)."""
    heard = {5: state(5, (1.0, 0.0, 3.0), v=(2.0, 0.0, 0.0), age=2.0)}
    place = clear_column(0, (0.0, 0.0, 3.0), heard, NOW, CLEAR, STALE, COAST, BRAKE)
    assert place is not None
    a, b = stop_segment(heard[5], COAST, BRAKE)
    for t in np.linspace(0.0, 1.0, 21):
        x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        assert math.hypot(place[0] - x, place[1] - y) >= CLEAR - 1e-9


def test_boxed_in_there_is_no_place() -> None:
    """Landed UAVs every 3 m out to 18 m: no point within 4 m of none, out to the last ring
    (8 rings of 2 m: 16 m)."""
    grid = [(3.0 * x, 3.0 * y) for x in range(-6, 7) for y in range(-6, 7)]
    heard = {i: state(i, (x, y, 0.0)) for i, (x, y) in enumerate(grid)}
    assert clear_column(999, (0.0, 0.0, 5.0), heard, NOW, CLEAR, STALE, COAST, BRAKE) is None


@given(others=st.lists(_place, max_size=12), own=_place)
@settings(max_examples=200, deadline=None)
def test_a_companion_alone_picks_the_place_the_ground_would(
        others: list[tuple[float, float, float]], own: tuple[float, float, float]) -> None:
    """With every state fresh, the companion's own choice is the ground's for one held UAV
    (:func:`gcs.landing.clear_places`, written for the mission's landing): the same rings,
    the same clearance, the same first clear point, or none for both."""
    heard = {i + 1: state(i + 1, p) for i, p in enumerate(others)}
    mine = clear_column(0, own, heard, NOW, CLEAR, STALE, COAST, BRAKE)
    ground = clear_places({0: own}, others, CLEAR)
    assert mine == (None if ground is None else ground[0])
    if mine is not None:
        assert mine[2] == own[2]
        assert all(math.hypot(mine[0] - q[0], mine[1] - q[1]) >= CLEAR for q in others)


def test_a_return_meets_the_uavs_above_in_the_column_and_a_land_those_below() -> None:
    """The return climbs straight up: a UAV above in the column is in the way (at one
    height, the higher id); one below is not (it holds: of a stacked pair the upper one
    goes), nor one 2 m or more across. A land meets exactly the others."""
    heard = {1: state(1, (0.5, 0.0, 6.0)), 2: state(2, (0.0, 1.0, 1.0)),
             3: state(3, (2.0, 0.0, 9.0)), 4: state(4, (0.0, 0.2, 4.0))}
    found = return_blockers(0, (0.0, 0.0, 4.0), heard, NOW, ACROSS, STALE, COAST, BRAKE)
    assert [b.uav_id for b in found] == [4, 1]
    by = {b.uav_id: b for b in found}
    assert by[1].below_m == -2.0 and by[1].describe() == "UAV 1 0.5 m across and 2.0 m above"
    assert blockers(0, (0.0, 0.0, 4.0), *heard.values()) == [2]
    # of UAV 4 and UAV 0 at one height, 4 (the higher id) may return, 0 may land
    assert return_blockers(4, (0.0, 0.2, 4.0), {0: state(0, (0.0, 0.0, 4.0))}, NOW,
                           ACROSS, STALE, COAST, BRAKE) == []


_column_of = st.lists(st.tuples(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7), st.floats(1, 20)),
                      min_size=2, max_size=8)


@given(stack=_column_of)
@settings(max_examples=200, deadline=None)
def test_of_a_stack_exactly_one_returns_and_exactly_one_lands(
        stack: list[tuple[float, float, float]]) -> None:
    """UAVs stacked less than 2 m across from one another: the top one alone may climb into its
    return, the bottom one alone may land."""
    heard = {i: state(i, p) for i, p in enumerate(stack)}
    go_up = [i for i, p in enumerate(stack)
             if not return_blockers(i, p, heard, NOW, ACROSS, STALE, COAST, BRAKE)]
    go_down = [i for i, p in enumerate(stack)
               if not landing_blockers(i, p, heard, NOW, ACROSS, STALE, COAST, BRAKE)]
    top = max(range(len(stack)), key=lambda i: (stack[i][2], i))
    bottom = min(range(len(stack)), key=lambda i: (stack[i][2], i))
    assert go_up == [top] and go_down == [bottom]
