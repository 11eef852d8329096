"""On a moving target: the velocity-damped law holds its slots; the paper's damping lags.

Oracle for the lag: with damping of the absolute velocity, a target at constant velocity
v_t and no limits, the formation settles where every u_i = 0 with v_i = v_t. Summing all
u_i (the pair terms cancel) gives the leader's lag exactly, kp x_L = -M k2 v_t; the
followers' offsets x_i solve -k1 sum_j phi(x_i - x_j) = k2 v_t, solved here with scipy.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import root

from companion.control import preset
from infoswarm.domain.plan import Plan
from sim_bridge.simulator import ScenarioSettings, flight_metrics, simulate
from sim_bridge.simulator.metrics import position_errors

STRAIGHT = ScenarioSettings(heading_amplitude_deg=0.0, duration_s=90.0)


def test_velocity_damped_law_holds_every_slot_within_0p1_m(alg2_plan: Plan) -> None:
    r = simulate(alg2_plan, preset("default"))  # the paper's scenario: the heading swings
    err = np.linalg.norm(position_errors(r), axis=2)
    settled = err[r.t >= 30.0]
    assert settled.max() < 0.1
    assert err[0].min() > 10.0  # it did have somewhere to go


def _equilibrium(plan: Plan, k1: float, k2: float, kp: float, l: float, vt: np.ndarray):  # type: ignore[no-untyped-def]
    m = plan.size

    def residual(x: np.ndarray) -> np.ndarray:
        x = x.reshape(m, 3)
        out = np.tile(-k2 * vt, (m, 1))
        for i, j in plan.edges:
            e = x[i] - x[j]
            g = e / (1.0 + e @ e / l**2)
            out[i] -= k1 * g
            out[j] += k1 * g
        out[plan.leader] -= kp * x[plan.leader]
        return out.ravel()

    sol = root(residual, np.zeros(3 * m), tol=1e-13)
    assert sol.success
    return sol.x.reshape(m, 3)


def test_absolute_damping_lags_by_the_force_balance(alg2_plan: Plan) -> None:
    # the lags reach past the assembly's inner radius (1 m): the law's own balance is
    # what this pins, so without the assembly
    s = preset("default", damping="absolute", limits=False, separation=False, assembly=False)
    r = simulate(alg2_plan, s, STRAIGHT)
    vt = np.array(STRAIGHT.target_velocity_mps)
    lag = position_errors(r)[-1]
    expected_leader = -alg2_plan.size * s.k2 * vt / s.kp  # 0.525 m behind
    np.testing.assert_allclose(lag[alg2_plan.leader], expected_leader, atol=1e-4)
    oracle = _equilibrium(alg2_plan, s.k1, s.k2, s.kp, s.length_scale_m, vt)
    np.testing.assert_allclose(lag, oracle, atol=1e-4)
    assert np.linalg.norm(lag, axis=1).min() > 0.5  # every UAV trails its slot


def test_target_damping_removes_that_lag(alg2_plan: Plan) -> None:
    s = preset("default", limits=False, separation=False)
    lag = position_errors(simulate(alg2_plan, s, STRAIGHT))[-1]
    assert np.linalg.norm(lag, axis=1).max() < 1e-6


def test_paper_preset_followers_never_catch_the_target(alg2_plan: Plan) -> None:
    """The paper's l = 1 m pull tops out at k1 / 2 per edge and fades as 1/|e|: the
    followers fall behind for good (spec "Flight control"); the leader keeps its lag."""
    r = simulate(alg2_plan, preset("paper"), STRAIGHT)
    err = np.linalg.norm(position_errors(r)[-1], axis=1)
    followers = np.delete(err, alg2_plan.leader)
    assert followers.min() > 30.0
    s = preset("paper")
    vt = float(np.linalg.norm(STRAIGHT.target_velocity_mps))
    degree = len(alg2_plan.neighbours(alg2_plan.leader))
    # the leader balances its damping and its neighbours' pull (each at most k1 l / 2)
    low, high = s.k2 * vt / s.kp, (s.k2 * vt + degree * s.k1 * s.length_scale_m / 2) / s.kp
    assert low < err[alg2_plan.leader] < high
    # and the followers still fall further behind at the end: there is no equilibrium
    e = np.linalg.norm(position_errors(r), axis=2)
    assert np.delete(e[-1] - e[-500], alg2_plan.leader).min() > 0.5


def test_default_reaches_its_slots_and_the_paper_preset_does_not(alg2_plan: Plan) -> None:
    default = flight_metrics(simulate(alg2_plan, preset("default")))
    paper = flight_metrics(simulate(alg2_plan, preset("paper")))
    assert default.final_position_error_m <= 0.05
    assert paper.final_position_error_m > 1.0
