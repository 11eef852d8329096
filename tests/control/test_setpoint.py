"""The velocity setpoint one period ahead, for the double integrator and a lagging vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control import (
    ControlParams,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    preset,
)
from companion.control.law import setpoint_horizon
from infoswarm.domain.plan import Plan
from sim_bridge.physics import double_integrator_step, lagged_velocity_step


@pytest.mark.parametrize("lag", [0.0, 0.1, 0.3, 1.0])
def test_one_vehicle_step_gives_the_commanded_acceleration(fixture_plan: Plan, lag: float) -> None:
    """Oracle: the vehicle models of sim_bridge.physics, one step from the same state."""
    params = ControlParams.from_settings(preset("default", vehicle_lag_s=lag, separation=False))
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    rng = np.random.default_rng(5)
    dt = 0.02
    for _ in range(20):
        p, v = rng.normal(scale=10.0, size=3), rng.normal(scale=1.0, size=3)
        own = UavKinematics(tuple(p), tuple(v))  # type: ignore[arg-type]
        sp = control_step(own, [], geo, TargetPrediction((0, 0, 0), (0.5, 0.3, 0)), dt, params)
        a = np.array(sp.accel)
        if lag == 0.0:
            _, v1, applied = double_integrator_step(p[None], v[None], a[None], dt)
            np.testing.assert_allclose(v1[0], sp.velocity, atol=1e-12)
        else:
            _, v1, applied = lagged_velocity_step(
                p[None], v[None], np.array([sp.velocity]), dt, lag
            )
        np.testing.assert_allclose(applied[0], a, atol=1e-9)


def test_horizon_is_dt_without_lag_and_tends_to_lag_plus_half_dt() -> None:
    assert setpoint_horizon(0.02, 0.0) == 0.02
    assert setpoint_horizon(0.0, 0.3) == 0.0
    assert setpoint_horizon(0.02, 0.3) == pytest.approx(0.3 + 0.01, rel=1e-3)
