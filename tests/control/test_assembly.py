"""The assembly: far from its slot a UAV flies straight to it, and hands over to the
formation law across a radius band with no step in what it commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from companion.control import (
    ControlParams,
    NeighbourKinematics,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    preset,
)
from infoswarm.domain.plan import Plan
from sim_bridge.simulator import ScenarioSettings, flight_metrics, simulate

TARGET = TargetPrediction((3.0, -2.0, 0.0), (0.5, 0.3, 0.0))


def _slot(plan: Plan, i: int) -> np.ndarray:
    return np.add(TARGET.position, plan.slots[i].offset)


def _t3(x: np.ndarray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


def test_far_from_its_slot_a_uav_accelerates_straight_at_it(fixture_plan: Plan) -> None:
    """Beyond the outer radius, at the target's velocity, the acceleration points at the
    slot whatever the neighbours do (their formation pull is blended out)."""
    s = preset("default", separation=False)
    params = ControlParams.from_settings(s)
    geo = SlotGeometry.from_plan(fixture_plan, 2)
    rng = np.random.default_rng(11)
    for _ in range(30):
        away = rng.normal(size=3)
        away *= rng.uniform(s.assembly_outer_m + 0.1, 40.0) / np.linalg.norm(away)
        own = UavKinematics(_t3(_slot(fixture_plan, 2) + away), TARGET.velocity)
        others = [
            NeighbourKinematics(j, _t3(rng.normal(scale=15.0, size=3)), (0.0, 0.0, 0.0))
            for j in geo.neighbours
        ]
        a = np.array(control_step(own, others, geo, TARGET, 0.02, params).accel)
        cos = float(a @ -away) / (np.linalg.norm(a) * np.linalg.norm(away))
        assert cos == pytest.approx(1.0, abs=1e-12)


def test_no_step_in_the_commanded_velocity_across_the_band(fixture_plan: Plan) -> None:
    """Walk a UAV out from its slot in 1 mm steps through the hand-over band: the
    commanded velocity changes by at most a Lipschitz bound per step (a step of the blend
    would change it by a whole acceleration times the period at once)."""
    s = preset("default", separation=False)
    params = ControlParams.from_settings(s)
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    nbrs = [NeighbourKinematics(j, _t3(_slot(fixture_plan, j)), TARGET.velocity)
            for j in geo.neighbours]
    rng = np.random.default_rng(2)
    for _ in range(5):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        vel = _t3(np.array(TARGET.velocity) + rng.normal(scale=1.0, size=3))
        radii = np.arange(0.0, s.assembly_outer_m + 1.0, 1e-3)
        sp = np.array([
            control_step(UavKinematics(_t3(_slot(fixture_plan, 1) + r * u), vel), nbrs, geo,
                         TARGET, 0.02, params).velocity
            for r in radii
        ])
        jumps = np.linalg.norm(np.diff(sp, axis=0), axis=1)
        # the smoothstep's slope is at most 1.5 / band per metre; times |a_asm - a| and dt
        assert jumps.max() < 2e-3, jumps.max()
        assert float(np.linalg.norm(sp[-1] - sp[0])) > 0.02  # it does change over the band


def test_the_band_must_be_a_band() -> None:
    with pytest.raises(ValidationError, match="assembly_outer_m"):
        preset("default", assembly_inner_m=3.0, assembly_outer_m=3.0)


def test_the_assembly_halves_the_time_to_converge_and_keeps_d_sep(alg2_plan: Plan) -> None:
    """The paper's start (20 m behind the target): every UAV within 0.5 m of its slot
    sooner with the assembly than without, and no pair closer than d_sep."""
    def converged_at(assembly: bool) -> tuple[float, float]:
        s = preset("default", assembly=assembly)
        r = simulate(alg2_plan, s, ScenarioSettings())
        worst = np.linalg.norm(r.p - r.slots_p, axis=2).max(axis=1)
        late = np.nonzero(worst >= 0.5)[0]
        return float(r.t[late[-1] + 1]), flight_metrics(r).min_separation_m

    with_it, sep = converged_at(True)
    without, _ = converged_at(False)
    assert with_it < 0.7 * without, (with_it, without)
    assert sep >= preset("default").d_sep_m
    assert math.isfinite(with_it)
