"""The batched law (simulator) and the per-UAV law (companion) agree to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control import (
    ControlParams,
    FormationArrays,
    NeighbourKinematics,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    control_step_batched,
    preset,
)
from infoswarm.domain.plan import Plan


def _t3(x: np.ndarray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


def _per_uav(plan: Plan, p, v, tp, tv, dt, params):  # type: ignore[no-untyped-def]
    out_v, out_a, out_y = [], [], []
    for i in range(plan.size):
        others = [NeighbourKinematics(j, _t3(p[j]), _t3(v[j])) for j in range(plan.size) if j != i]
        sp = control_step(
            UavKinematics(_t3(p[i]), _t3(v[i])),
            others,
            SlotGeometry.from_plan(plan, i),
            TargetPrediction(_t3(tp), _t3(tv)),
            dt,
            params,
        )
        out_v.append(sp.velocity)
        out_a.append(sp.accel)
        out_y.append(sp.yaw)
    return np.array(out_v), np.array(out_a), np.array(out_y)


def _assert_agree(plan, f, p, v, tp, tv, params) -> None:  # type: ignore[no-untyped-def]
    b = control_step_batched(p, v, f, tp, tv, 0.02, params)
    sv, sa, sy = _per_uav(plan, p, v, tp, tv, 0.02, params)
    np.testing.assert_allclose(b.velocity, sv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.accel, sa, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.yaw, sy, rtol=0, atol=1e-12)


CASES = [
    {"law": law, "separation": sep, "limits": lim}
    for law in ("log", "quadratic", "apf")
    for sep in (True, False)
    for lim in (True, False)
] + [
    {"damping": "absolute", "length_scale_m": 1.0},
    {"orphan_tracks_slot": False},
    {"vehicle_lag_s": 0.3},
]


@pytest.mark.parametrize("changes", CASES, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_batched_and_per_uav_agree(fixture_plan: Plan, changes: dict[str, object]) -> None:
    params = ControlParams.from_settings(preset("default", **changes))
    f = FormationArrays.from_plan(fixture_plan)
    rng = np.random.default_rng(7)
    m = fixture_plan.size
    for trial in range(40):
        # a mix of far and close states so every branch (zones, APF range, limits) is hit
        scale = [0.5, 3.0, 20.0][trial % 3]
        p = rng.normal(scale=scale, size=(m, 3)) + fixture_plan.offsets()
        v = rng.normal(scale=3.0, size=(m, 3))
        if trial % 5 == 0:
            p[2] = p[1]  # a coincident pair
        tp, tv = rng.normal(size=3), rng.normal(scale=0.5, size=3)
        _assert_agree(fixture_plan, f, p, v, tp, tv, params)


def test_agreement_covers_active_separation_and_limits(fixture_plan: Plan) -> None:
    """The random states above do reach the branches the comparison is meant to cover."""
    params = ControlParams.from_settings(preset("default"))
    f = FormationArrays.from_plan(fixture_plan)
    rng = np.random.default_rng(7)
    p = rng.normal(scale=0.5, size=(6, 3)) + fixture_plan.offsets()
    p[2] = p[1]
    v = rng.normal(scale=3.0, size=(6, 3))
    plain = control_step_batched(
        p,
        v,
        f,
        np.zeros(3),
        np.zeros(3),
        0.02,
        ControlParams.from_settings(preset("default", separation=False)),
    )
    b = control_step_batched(p, v, f, np.zeros(3), np.zeros(3), 0.02, params)
    assert np.abs(b.accel - plain.accel).max() > 0.1  # the separation push acted
    assert np.linalg.norm(b.accel, axis=1).max() == pytest.approx(3.0)  # a_max reached


def _ring_plan(m: int) -> Plan:
    from infoswarm.domain.plan import PlanFigures, Sensor, Slot

    slots = tuple(
        Slot(
            index=k,
            sensor=Sensor.CAMERA,
            offset=(12.0 * np.cos(2 * np.pi * k / m), 12.0 * np.sin(2 * np.pi * k / m), 0.0),
        )
        for k in range(m)
    )
    zero = PlanFigures(
        logdet_f=0, objective_j=0, gamma=0, sinr_mean_db=0, sinr_min_db=0, sinr_floor_met=False
    )
    edges = tuple((k, k + 1) for k in range(m - 1))
    return Plan(
        plan_id="ring", created_unix=0, variant="test", target=(0, 0, 0), slots=slots,
        edges=edges, leader=m // 2, figures=zero,
    )  # fmt: skip


@pytest.mark.parametrize("law", ["log", "apf"])
def test_large_swarm_path_with_distance_screen_agrees(law: str) -> None:
    """Above SMALL_SWARM UAVs the batched separation screens pairs by distance first."""
    from companion.control.batched import SMALL_SWARM

    plan = _ring_plan(SMALL_SWARM + 6)
    params = ControlParams.from_settings(preset("default", law=law))
    f = FormationArrays.from_plan(plan)
    assert f.pair_i is None  # the screened path
    rng = np.random.default_rng(11)
    for _ in range(5):
        p = plan.offsets() + rng.normal(scale=1.5, size=(plan.size, 3))
        v = rng.normal(scale=3.0, size=(plan.size, 3))
        tp, tv = rng.normal(size=3), rng.normal(scale=0.5, size=3)
        _assert_agree(plan, f, p, v, tp, tv, params)
