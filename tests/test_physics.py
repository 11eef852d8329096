"""Shared vehicle physics: limits hold, the lag matches its closed form, yaw turns short."""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.physics import Limits, double_integrator_step, lagged_velocity_step, yaw_step


def test_lag_matches_closed_form_without_limits() -> None:
    tau, dt, n = 0.3, 0.02, 50
    p = np.zeros((1, 3))
    v = np.zeros((1, 3))
    cmd = np.array([[2.0, -1.0, 0.5]])
    for _ in range(n):
        p, v, _ = lagged_velocity_step(p, v, cmd, dt, tau)
    expected = cmd * (1 - math.exp(-n * dt / tau))
    np.testing.assert_allclose(v, expected, rtol=1e-12)


def test_lag_respects_speed_and_acceleration_limits() -> None:
    rng = np.random.default_rng(1)
    lim = Limits(v_max=5.0, a_max=3.0)
    p = np.zeros((20, 3))
    v = np.zeros((20, 3))
    for _ in range(200):
        cmd = rng.normal(scale=20.0, size=(20, 3))
        v_old = v
        p, v, a = lagged_velocity_step(p, v, cmd, 0.02, 0.1, lim)
        assert np.all(np.linalg.norm(v, axis=1) <= 5.0 + 1e-9)
        assert np.all(np.linalg.norm(a, axis=1) <= 3.0 + 1e-9)
        np.testing.assert_allclose(a, (v - v_old) / 0.02, atol=1e-9)


def test_double_integrator_is_exact_for_constant_input_and_limited() -> None:
    dt = 0.01
    p = np.zeros((1, 3))
    v = np.zeros((1, 3))
    u = np.array([[1.0, 0.0, 0.0]])
    for _ in range(100):
        p, v, _ = double_integrator_step(p, v, u, dt)
    np.testing.assert_allclose(v[0, 0], 1.0, rtol=1e-12)
    # semi-implicit Euler: p = dt^2 * n (n+1) / 2
    np.testing.assert_allclose(p[0, 0], dt * dt * 100 * 101 / 2, rtol=1e-12)
    _, v2, a2 = double_integrator_step(p, v, np.array([[100.0, 0, 0]]), dt, Limits(1.5, 3.0))
    assert np.linalg.norm(a2) <= 3.0 + 1e-12
    assert np.linalg.norm(v2) <= 1.5 + 1e-12


def test_yaw_turns_the_short_way_at_bounded_rate() -> None:
    yaw = np.array([math.radians(170.0)])
    cmd = np.array([math.radians(-170.0)])
    out = yaw_step(yaw, cmd, 0.1, math.radians(50.0))
    # 20 deg the short way across +-180; 5 deg allowed this step
    assert math.isclose(float(out[0]), math.radians(175.0), abs_tol=1e-12)
    done = yaw_step(yaw, cmd, 1.0, math.radians(50.0))
    assert math.isclose(float(done[0]), math.radians(-170.0), abs_tol=1e-12)


def test_the_released_target_speeds_up_smoothly() -> None:
    """The ramp is 0 at rest, 1 after it, its velocity continuous and its acceleration
    bounded by v pi / 2T; integrated, the target lags the unramped one by v T / 2."""
    import math

    import numpy as np

    from sim_bridge.simulator.scenario import ScenarioSettings
    from sim_bridge.target_truth import MovingTarget, start_ramp

    assert start_ramp(0.0, 5.0) == 0.0 and start_ramp(5.0, 5.0) == 1.0
    ts = np.linspace(0.0, 5.0, 5001)
    ramp = np.array([start_ramp(t, 5.0) for t in ts])
    assert np.max(np.abs(np.diff(ramp) / np.diff(ts))) <= math.pi / 10 + 1e-6
    s = ScenarioSettings()
    ramped, plain = MovingTarget(s, np.zeros(3), ramp_s=5.0), MovingTarget(s, np.zeros(3))
    for t in np.arange(0.01, 10.0, 0.01):
        ramped.advance(float(t))
        plain.advance(float(t))
    lag = np.linalg.norm(plain.position - ramped.position)
    speed = np.linalg.norm(plain.velocity)
    assert abs(lag - speed * 2.5) < 0.05 * speed * 2.5
    np.testing.assert_allclose(ramped.velocity, plain.velocity)
