"""The paper's scenario: the target's track, the start line, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import preset
from infoswarm.domain.plan import Plan
from infoswarm.errors import SettingsError
from sim_bridge.simulator import ScenarioSettings, flight_metrics, simulate
from sim_bridge.simulator.scenario import start_line, target_track


def test_target_keeps_its_speed_and_swings_its_heading_by_15_deg() -> None:
    s = ScenarioSettings()
    pos, vel = target_track(s, np.zeros(3))
    speed = np.linalg.norm(vel, axis=1)
    np.testing.assert_allclose(speed, math.hypot(0.5, 0.3), rtol=1e-12)
    heading = np.degrees(np.arctan2(vel[:, 1], vel[:, 0]) - math.atan2(0.3, 0.5))
    np.testing.assert_allclose([heading.max(), heading.min()], [15.0, -15.0], atol=1e-3)
    # position: the integral of the velocity (trapezoid; central differences recover it)
    np.testing.assert_allclose(np.diff(pos, axis=0) / s.dt, 0.5 * (vel[1:] + vel[:-1]))
    assert pos.shape == (s.steps + 1, 3) and s.steps == 3000


def test_start_line_is_20_m_behind_the_target_3_m_apart_at_its_height() -> None:
    s = ScenarioSettings()
    target0 = np.array([1.0, 2.0, 3.0])
    p = start_line(s, 6, target0)
    centre = p.mean(axis=0)
    np.testing.assert_allclose(np.linalg.norm(centre - target0), 20.0)
    behind = (centre - target0)[:2] @ np.array([0.5, 0.3])
    assert behind < 0  # opposite the target's velocity
    np.testing.assert_allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), 3.0)
    np.testing.assert_allclose(p[:, 2], 3.0)


def test_noise_is_seeded(fixture_plan: Plan) -> None:
    noisy = ScenarioSettings(state_noise_m=0.05, duration_s=5.0, seed=3)
    a = simulate(fixture_plan, preset("default"), noisy)
    b = simulate(fixture_plan, preset("default"), noisy)
    c = simulate(fixture_plan, preset("default"), noisy.model_copy(update={"seed": 4}))
    clean = simulate(fixture_plan, preset("default"), noisy.model_copy(update={"state_noise_m": 0}))
    np.testing.assert_array_equal(a.p, b.p)
    assert np.abs(a.p - c.p).max() > 1e-4
    assert np.abs(a.p - clean.p).max() > 1e-4


def test_vehicles_can_step_faster_than_the_controller(fixture_plan: Plan) -> None:
    """Physics at 200 Hz, control at 50 Hz (setpoint held): the same flight, closely."""
    base = ScenarioSettings(duration_s=40.0)
    fine = base.model_copy(update={"rate_hz": 200.0})
    a = flight_metrics(simulate(fixture_plan, preset("default"), base))
    b = flight_metrics(simulate(fixture_plan, preset("default"), fine))
    assert b.final_position_error_m < 0.05
    assert abs(a.e_total - b.e_total) < 0.05 * a.e_total
    assert abs(a.path_length_m - b.path_length_m) < 0.02 * a.path_length_m


def test_control_rate_must_divide_the_step_rate(fixture_plan: Plan) -> None:
    with pytest.raises(SettingsError, match=r"control\.rate_hz"):
        simulate(fixture_plan, preset("default", rate_hz=30.0), ScenarioSettings())
