"""The landing formation (gcs.landing): columns apart, heights kept, least travel."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.testing import make_plan
from gcs.landing import (
    LandingSettings,
    clear_places,
    closest_columns_m,
    landing_offsets,
    landing_plan,
    ring_points,
    stacked_holds,
)
from gcs.planning import plan_formation
from gcs.settings import FLOWN_PLAN, FLOWN_SLOT_SPACING_M
from infoswarm.columns import LANDING_VARIANT, relocation_plan


def pairwise_min(xy: np.ndarray) -> float:
    return min(math.dist(a, b) for a, b in itertools.combinations(xy, 2))


@given(count=st.integers(1, 80), inner=st.floats(0.0, 20.0), c=st.floats(0.5, 8.0))
@settings(max_examples=200, deadline=None)
def test_ring_points_are_enough_and_apart(count: int, inner: float, c: float) -> None:
    pts = ring_points(count, inner, c)
    assert len(pts) >= count
    if len(pts) > 1:
        assert pairwise_min(pts) >= c * (1 - 1e-9)
    assert np.linalg.norm(pts, axis=1).min() >= min(max(inner, c), 1e9) - 1e-9


def test_a_formation_with_columns_apart_needs_no_spread() -> None:
    o = np.array([[6.0, 0.0, 1.0], [0.0, 6.0, -1.0], [-6.0, 0.0, 0.0]])
    assert landing_offsets(o, 4.0) is None
    plan = make_plan([tuple(r) for r in o], [3, 4, 5])
    assert landing_plan(plan, LandingSettings(), (1.0, 2.0, 0.0)) is None


def test_stacked_slots_land_down_columns_of_their_own() -> None:
    o = np.array([[6.0, 0.0, -1.0], [6.0, 0.0, 1.0], [0.0, 6.0, -1.0], [0.0, 6.0, 1.0]])
    spread = landing_offsets(o, 4.0)
    assert spread is not None
    assert closest_columns_m(spread) >= 4.0 - 1e-9
    np.testing.assert_array_equal(spread[:, 2], o[:, 2])  # heights kept


def test_the_assignment_is_the_least_squared_travel() -> None:
    """Against every way of giving the slots distinct ring points (brute force)."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        o = np.column_stack([rng.uniform(-4, 4, (5, 2)), rng.uniform(-1, 1, 5)])
        o[1, :2] = o[0, :2]  # one stacked pair: a spread is needed
        c = 3.0
        spread = landing_offsets(o, c)
        assert spread is not None
        pts = ring_points(len(o), float(np.linalg.norm(o[:, :2], axis=1).min()), c)
        best = min(sum(float(np.sum((o[i, :2] - pts[p]) ** 2)) for i, p in enumerate(perm))
                   for perm in itertools.permutations(range(len(pts)), len(o)))
        assert float(np.sum((spread[:, :2] - o[:, :2]) ** 2)) == pytest.approx(best)


@pytest.mark.parametrize("uavs", [24, 48])
def test_the_planners_dense_formations_get_landing_columns(uavs: int) -> None:
    """The demo's plans at 24 and 48 (every UAV flown) stack slots: the landing plan
    spreads them, keeps each UAV's slot index, height, graph and leader."""
    lidars = uavs // 6
    s = FLOWN_PLAN.model_copy(update={
        "target_enu_m": (14.0, 23.0, 8.0),
        "allocation": FLOWN_PLAN.allocation.model_copy(
            update={"threshold": -1000.0, "n_max": uavs}),
        "sensors": FLOWN_PLAN.sensors.model_copy(update={
            "camera": FLOWN_PLAN.sensors.camera.model_copy(
                update={"fleet_max": uavs - lidars}),
            "lidar": FLOWN_PLAN.sensors.lidar.model_copy(update={"fleet_max": lidars}),
        }),
    })
    plan = plan_formation(s).plan
    assert plan.size == uavs
    # a flown plan keeps its slots outside each other's separation zone (gcs.settings)
    assert pairwise_min(plan.offsets()) >= FLOWN_SLOT_SPACING_M * (1 - 1e-9)
    assert closest_columns_m(plan.offsets()) < 2.0  # stacked: landing straight would meet
    dumped = plan.model_dump()
    for k, slot in enumerate(dumped["slots"]):
        slot["uav_id"] = 100 + k
    plan = type(plan).model_validate(dumped)
    anchor = (3.0, -4.0, 0.5)  # the target estimate when the landing begins
    land = landing_plan(plan, LandingSettings(), anchor)
    assert land is not None and land.variant == LANDING_VARIANT
    # flown about that fixed point, without a target estimate (a swarm that lost it)
    assert land.anchored and not plan.anchored and land.target == anchor
    spread = land.offsets()
    assert closest_columns_m(spread) >= LandingSettings().clearance_m - 1e-9
    np.testing.assert_allclose(spread[:, 2], plan.offsets()[:, 2])
    assert [s.uav_id for s in land.slots] == [s.uav_id for s in plan.slots]
    assert land.edges == plan.edges and land.leader == plan.leader
    # no UAV is sent far: the rings start at the formation's own radius
    travel = np.linalg.norm(spread[:, :2] - plan.offsets()[:, :2], axis=1)
    assert travel.max() < 4 * LandingSettings().clearance_m


def test_stacked_uavs_that_cannot_spread_do_not_land_onto_each_other() -> None:
    """Landing straight down without the landing formation (a total hold): the lowest of
    a stack lands, the UAVs over it (or over a landed one, or over a held one: it stays)
    hold; side by side at d_sep or more across, all land."""
    flying = {13: (20.8, 35.3, 0.7), 22: (20.9, 35.3, 4.2),  # the demo's 0.46 m pair
              5: (30.0, 0.0, 6.0), 6: (32.5, 0.0, 4.0),  # 2.5 m across: both land
              7: (50.0, 0.0, 3.0), 8: (51.5, 0.0, 6.0), 9: (53.0, 0.0, 9.0)}  # a staircase
    landed = {1: (70.0, 0.0, 0.0)}
    flying[2] = (70.5, 0.5, 5.0)  # over a landed one
    assert stacked_holds(flying, landed, 2.0) == [2, 8, 9, 22]
    # 9 is 3 m across from 7, but 1.5 m from the held 8, which stays where it is
    assert stacked_holds({7: flying[7], 8: flying[8], 9: flying[9]}, {}, 2.0) == [8, 9]
    flying.pop(8)
    assert stacked_holds({7: flying[7], 9: flying[9]}, {}, 2.0) == []


@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0, 30)),
                min_size=1, max_size=30), st.floats(0.5, 5.0))
@settings(max_examples=200, deadline=None)
def test_the_uavs_that_land_are_never_over_another(points: list[tuple[float, float, float]],
                                                   across: float) -> None:
    flying = dict(enumerate(points))
    held = set(stacked_holds(flying, {}, across))
    landing = [p for u, p in flying.items() if u not in held]
    for a, b in itertools.combinations(landing, 2):
        assert math.hypot(a[0] - b[0], a[1] - b[1]) >= across  # none comes down on another
    for u in held:  # and each held one has a reason: a UAV below it, that close across
        p = flying[u]
        assert any(math.hypot(p[0] - q[0], p[1] - q[1]) < across and (q[2], v) < (p[2], u)
                   for v, q in flying.items() if v != u)


def _across(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_a_held_uav_moves_to_the_nearest_clear_column_at_its_height() -> None:
    """UAV 22 held 0.1 m across and 3.5 m above the landed UAV 13 (the 48-UAV run's pair);
    UAV 5 held already clear stays where it is."""
    landed = [(20.8, 35.3, 0.0)]
    places = clear_places({22: (20.9, 35.3, 4.2), 5: (40.0, 0.0, 6.0)}, landed, 4.0)
    assert places is not None
    assert places[5] == (40.0, 0.0, 6.0)
    assert places[22][2] == 4.2  # its own height
    assert _across(places[22], landed[0]) >= 4.0
    assert _across(places[22], (20.9, 35.3)) <= 4.0 + 0.1  # the first ring that is clear


def test_two_held_over_one_landed_take_columns_clear_of_each_other() -> None:
    places = clear_places({1: (0.0, 0.0, 4.0), 2: (0.2, 0.0, 6.0)}, [(0.0, 0.1, 0.0)], 4.0)
    assert places is not None
    assert _across(places[1], places[2]) >= 4.0
    assert all(_across(p, (0.0, 0.1)) >= 4.0 for p in places.values())


def test_no_clear_column_within_the_rings_is_none() -> None:
    crowd = [(2.0 * i, 2.0 * j, 0.0) for i in range(-12, 13) for j in range(-12, 13)]
    assert clear_places({1: (0.5, 0.5, 5.0)}, crowd, 4.0) is None


@given(held=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(1, 20)),
                     min_size=1, max_size=6),
       others=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(0, 20)),
                       max_size=8))
@settings(max_examples=200, deadline=None)
def test_clear_places_are_clear_near_and_at_their_height(
        held: list[tuple[float, float, float]], others: list[tuple[float, float, float]]
) -> None:
    c = 4.0
    start = dict(enumerate(held))
    places = clear_places(start, others, c)
    if places is None:
        return
    assert places.keys() == start.keys()
    for u, p in places.items():
        assert p[2] == start[u][2]
        assert _across(p, start[u]) <= 8 * c / 2 + 1e-9  # within the rings
        assert all(_across(p, q) >= c for q in others)
        assert all(_across(p, places[v]) >= c for v in places if v != u)


def test_the_relocation_plan_is_anchored_at_the_places_with_the_sensors_flown() -> None:
    flown = make_plan([(6.0, 0.0, 4.0), (0.0, 6.0, 4.0), (-6.0, 0.0, 4.0)], [3, 7, 9])
    flown = type(flown).model_validate({**flown.model_dump(), "slots": [
        {**s.model_dump(), "sensor": "lidar" if s.uav_id == 9 else "camera"}
        for s in flown.slots]})
    plan = relocation_plan(flown, {9: (1.0, 2.0, 5.0), 3: (10.0, 0.0, 4.0)})
    assert plan.anchored and plan.target == (0.0, 0.0, 0.0) and plan.variant == LANDING_VARIANT
    assert [(s.uav_id, s.offset, s.sensor.value) for s in plan.slots] == [
        (3, (10.0, 0.0, 4.0), "camera"), (9, (1.0, 2.0, 5.0), "lidar")]
    assert plan.edges == ((0, 1),) and plan.leader == 0
    with pytest.raises(ValueError, match="UAV 4 has no slot"):
        relocation_plan(flown, {4: (0.0, 0.0, 5.0)})
