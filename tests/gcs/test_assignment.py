"""Slot assignment: optimal against brute force, sensors matched, shortages refused."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from gcs.assignment import OnlineUav, assign_slots
from infoswarm.domain.plan import Plan, Sensor
from infoswarm.errors import PlanningError


def make_plan(sensors: list[Sensor], rng: np.random.Generator) -> Plan:
    m = len(sensors)
    data: dict[str, Any] = {
        "plan_id": "a",
        "created_unix": 0.0,
        "variant": "test",
        "target": (1.0, 2.0, 10.0),
        "slots": [
            {"index": i, "sensor": s.value, "offset": tuple(rng.uniform(-8, 8, 3))}
            for i, s in enumerate(sensors)
        ],
        "edges": [(i, i + 1) for i in range(m - 1)],
        "leader": 0,
        "figures": {
            "logdet_f": 0.0, "objective_j": 0.0, "gamma": 0.0,
            "sinr_mean_db": 0.0, "sinr_min_db": 0.0, "sinr_floor_met": True,
        },
    }
    return Plan.model_validate(data)


def brute_force(plan: Plan, fleet: list[OnlineUav]) -> float:
    """Minimum total travel over every type-matched injection of slots into UAVs."""
    pos = np.asarray(plan.target) + plan.offsets()
    best = np.inf
    for perm in itertools.permutations(fleet, plan.size):
        if any(u.sensor is not s.sensor for u, s in zip(perm, plan.slots, strict=True)):
            continue
        cost = sum(
            float(np.linalg.norm(np.asarray(u.position) - pos[i])) for i, u in enumerate(perm)
        )
        best = min(best, cost)
    return best


@pytest.mark.parametrize("seed", range(20))
def test_assignment_is_optimal_and_type_matched(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sensors = [Sensor.LIDAR] * int(rng.integers(1, 3)) + [Sensor.CAMERA] * int(rng.integers(1, 4))
    plan = make_plan(sensors, rng)
    n_cam = sensors.count(Sensor.CAMERA) + int(rng.integers(0, 2))
    n_lid = sensors.count(Sensor.LIDAR) + int(rng.integers(0, 2))
    kinds = [Sensor.CAMERA] * n_cam + [Sensor.LIDAR] * n_lid
    fleet = [
        OnlineUav(uav_id=10 + k, sensor=s, position=tuple(rng.uniform(-30, 30, 3)))
        for k, s in enumerate(kinds)
    ]
    out = assign_slots(plan, fleet)
    for slot in out.plan.slots:
        assert slot.uav_id is not None
        uav = next(u for u in fleet if u.uav_id == slot.uav_id)
        assert uav.sensor is slot.sensor
    assert out.total_travel_m == pytest.approx(brute_force(plan, fleet), rel=1e-12)
    assert len(out.unassigned) == len(fleet) - plan.size


def test_uses_the_target_where_it_is_now() -> None:
    plan = make_plan([Sensor.CAMERA], np.random.default_rng(0))
    uav = OnlineUav(uav_id=1, sensor=Sensor.CAMERA, position=(0.0, 0.0, 0.0))
    moved = np.asarray(plan.target) + np.array([100.0, 0.0, 0.0])
    near = assign_slots(plan, [uav]).total_travel_m
    far = assign_slots(plan, [uav], target=moved).total_travel_m
    assert far > near + 50.0


def test_refuses_a_fleet_short_of_a_sensor() -> None:
    plan = make_plan([Sensor.LIDAR, Sensor.CAMERA], np.random.default_rng(0))
    cams = [OnlineUav(uav_id=i, sensor=Sensor.CAMERA, position=(0.0, 0.0, 0.0)) for i in range(3)]
    with pytest.raises(PlanningError, match="1 lidar slots but only 0 lidar UAVs"):
        assign_slots(plan, cams)
