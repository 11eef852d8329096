"""Shared fixtures of the planning tests: default settings, a small grid, the default plan."""

from __future__ import annotations

import pytest

from gcs.planning import PlanningResult, PlanSettings, plan_formation
from gcs.planning.grid import CandidateSet, default_candidates
from gcs.planning.settings import GridSettings


@pytest.fixture(scope="session")
def settings() -> PlanSettings:
    return PlanSettings()


@pytest.fixture(scope="session")
def small_settings() -> PlanSettings:
    """8 grid points (d = 6 m, az every 90 deg, el +-20 deg): 16 candidates."""
    return PlanSettings(grid=GridSettings(d_min_m=6.0, d_max_m=6.0, az_step_deg=90.0,
                                          el_step_deg=40.0))


@pytest.fixture(scope="session")
def small_v(small_settings: PlanSettings) -> CandidateSet:
    return default_candidates(small_settings)


@pytest.fixture(scope="session")
def result(settings: PlanSettings) -> PlanningResult:
    return plan_formation(settings)
