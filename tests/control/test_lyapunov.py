"""The closed loop's Lyapunov function (paper eq. eiubgvsajcw, constants made consistent).

Oracles: dV/dt along the vector field, by central finite differences, equals
-k2 sum |w_i|^2 at random states; along a simulated flight V never increases beyond
rounding; and the formation converges (every |e_ij| < 0.05 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.control import (
    ControlParams,
    FormationArrays,
    control_step_batched,
    lyapunov,
    preset,
)
from infoswarm.domain.plan import Plan
from sim_bridge.simulator import ScenarioSettings, simulate

STILL = ScenarioSettings(target_velocity_mps=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("law", ["log", "quadratic"])
@pytest.mark.parametrize("damping", ["target", "absolute"])
@pytest.mark.parametrize("mass", [1.0, 2.5])
def test_dv_dt_equals_minus_k2_w_squared(
    fixture_plan: Plan, law: str, damping: str, mass: float
) -> None:
    """For a target at constant velocity (damping 'target') or at rest (either damping)."""
    s = preset("default", law=law, damping=damping, limits=False, separation=False, mass_kg=mass,
               assembly=False)
    params = ControlParams.from_settings(s)
    f = FormationArrays.from_plan(fixture_plan)
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(50):
        p = rng.normal(scale=8.0, size=(6, 3))
        v = rng.normal(scale=2.0, size=(6, 3))
        tp = rng.normal(size=3)
        tv = rng.normal(scale=0.6, size=3) if damping == "target" else np.zeros(3)
        a = control_step_batched(p, v, f, tp, tv, 0.02, params).accel
        plus = lyapunov(p + h * v, v + h * a, f, tp + h * tv, tv, params)
        minus = lyapunov(p - h * v, v - h * a, f, tp - h * tv, tv, params)
        w = v - tv
        expected = -params.k2 * float(np.sum(w * w))
        assert (plus - minus) / (2 * h) == pytest.approx(expected, rel=1e-5, abs=1e-6)


def test_paper_constants_do_not_close(fixture_plan: Plan) -> None:
    """With the paper's k3 = kp (instead of kp / 2) dV/dt has an indefinite term: the
    derivation in docs/control.md is needed, and this test shows the difference."""
    params = ControlParams.from_settings(
        preset("default", limits=False, separation=False, assembly=False)
    )
    f = FormationArrays.from_plan(fixture_plan)
    p = fixture_plan.offsets() + 1.0
    v = np.zeros((6, 3))
    v[f.leader] = (1.0, 0.0, 0.0)
    tp = np.zeros(3)
    lead = p[f.leader] - f.offsets[f.leader] - tp
    a = control_step_batched(p, v, f, tp, np.zeros(3), 0.02, params).accel
    h = 1e-6

    def paper_v(x: np.ndarray, y: np.ndarray) -> float:  # V with k3 = kp
        extra = 0.5 * params.kp * float(np.sum((x[f.leader] - f.offsets[f.leader]) ** 2))
        return lyapunov(x, y, f, tp, np.zeros(3), params) + extra

    rate = (paper_v(p + h * v, v + h * a) - paper_v(p - h * v, v - h * a)) / (2 * h)
    consistent = -params.k2 * float(np.sum(v * v))
    assert rate - consistent == pytest.approx(params.kp * float(lead @ v[f.leader]), rel=1e-5)
    assert rate > 0  # the paper's V grows here


@pytest.mark.parametrize("law", ["log", "quadratic"])
def test_v_never_increases_and_the_formation_converges(alg2_plan: Plan, law: str) -> None:
    s = preset("default", law=law, limits=False, separation=False, assembly=False)
    params = ControlParams.from_settings(s)
    f = FormationArrays.from_plan(alg2_plan)
    r = simulate(alg2_plan, s, STILL)
    values = np.array(
        [lyapunov(r.p[k], r.v[k], f, r.target_p[k], r.target_v[k], params) for k in range(r.t.size)]
    )
    assert values[0] > 1000.0  # the start is far from the formation
    assert np.diff(values).max() <= 1e-9 * values[0]
    assert values[-1] < 1e-6 * values[0]
    q = r.p[-1] - r.offsets
    worst = max(float(np.linalg.norm(q[i] - q[j])) for i, j in alg2_plan.edges)
    assert worst < 0.05


@pytest.mark.parametrize("law", ["log", "quadratic"])
def test_inside_the_hand_over_radius_the_assembly_leaves_the_law_alone(
    fixture_plan: Plan, law: str
) -> None:
    """Every UAV within assembly_inner_m of its slot: dV/dt = -k2 sum |w|^2 with the
    assembly on, and the acceleration is the formation law's to the last bit."""
    s = preset("default", law=law, limits=False, separation=False)
    assert s.assembly
    params = ControlParams.from_settings(s)
    bare = ControlParams.from_settings(s.model_copy(update={"assembly": False}))
    f = FormationArrays.from_plan(fixture_plan)
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(50):
        tp = rng.normal(size=3)
        tv = rng.normal(scale=0.6, size=3)
        step = rng.normal(size=(6, 3))
        radius = rng.uniform(0.0, 0.999 * s.assembly_inner_m, size=6)
        p = f.offsets + tp + step / np.linalg.norm(step, axis=1)[:, None] * radius[:, None]
        v = rng.normal(scale=2.0, size=(6, 3))
        a = control_step_batched(p, v, f, tp, tv, 0.02, params).accel
        np.testing.assert_array_equal(a, control_step_batched(p, v, f, tp, tv, 0.02, bare).accel)
        plus = lyapunov(p + h * v, v + h * a, f, tp + h * tv, tv, params)
        minus = lyapunov(p - h * v, v - h * a, f, tp - h * tv, tv, params)
        expected = -params.k2 * float(np.sum((v - tv) ** 2))
        assert (plus - minus) / (2 * h) == pytest.approx(expected, rel=1e-5, abs=1e-6)


def test_with_the_assembly_v_falls_once_every_uav_is_inside_the_radius(alg2_plan: Plan) -> None:
    """From the start line with the assembly on (no limits, no separation): once every
    UAV is within the hand-over radius, V never increases while they stay there, and the
    formation converges."""
    s = preset("default", limits=False, separation=False)
    params = ControlParams.from_settings(s)
    f = FormationArrays.from_plan(alg2_plan)
    r = simulate(alg2_plan, s, STILL)
    slot_err = np.linalg.norm(r.p - r.slots_p, axis=2).max(axis=1)
    inside = slot_err < s.assembly_inner_m
    first = int(np.argmax(inside))
    assert inside[first] and not inside[0]
    last = first + int(np.argmin(inside[first:])) if not inside[first:].all() else r.t.size
    values = np.array([
        lyapunov(r.p[k], r.v[k], f, r.target_p[k], r.target_v[k], params)
        for k in range(first, last)
    ])
    assert last - first > 50  # a real stretch of flight, not a sample or two
    assert np.diff(values).max() <= 1e-9 * values[0]
    q = r.p[-1] - r.offsets
    assert max(float(np.linalg.norm(q[i] - q[j])) for i, j in alg2_plan.edges) < 0.05
