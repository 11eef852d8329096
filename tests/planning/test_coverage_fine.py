"""Gamma on the resolution-independent measure: against the closed-form continuous limit,
converged between 360 and 3600 directions, and what the refinement's old gain was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planning import PlanningResult, PlanSettings
from gcs.planning.coverage import (
    Directions,
    continuous_gamma,
    fine_directions,
    gamma,
    paper_directions,
    sensor_fov,
)
from gcs.planning.grid import spherical_to_enu
from gcs.planning.planner import VARIANTS
from gcs.planning.refine import _turn

S = PlanSettings()
COV = S.coverage


def one_uav_limit(d: float, hfov: float) -> float:
    """One UAV in range: xi = hfov / 2 pi, mean intensity (d_ref / d)^2 (1 / 2 pi)
    int_{-hfov/2}^{hfov/2} exp(-phi^2 / 2 sigma^2) dphi, written out here."""
    sigma = math.radians(COV.sigma_deg)
    integral = sigma * math.sqrt(2 * math.pi) * math.erf(hfov / 2 / (math.sqrt(2) * sigma))
    return hfov / (2 * math.pi) * (COV.d_ref_m / d) ** 2 * integral / (2 * math.pi)


@pytest.mark.parametrize("az_deg, d, hfov_deg", [(0.0, 6.0, 50.0), (37.3, 9.0, 50.0),
                                                 (-171.1, 12.0, 80.0), (90.0, 7.0, 10.0)])
def test_one_uav_against_the_continuous_integral(az_deg: float, d: float,
                                                 hfov_deg: float) -> None:
    r = spherical_to_enu(np.array([d]), np.radians([az_deg]), np.radians([10.0]))
    hfov, reach = np.radians([hfov_deg]), np.array([15.0])
    exact = one_uav_limit(d, math.radians(hfov_deg))  # q falls with the 3D distance
    assert continuous_gamma(r, hfov, reach, COV) == pytest.approx(exact, rel=1e-12)
    fine = float(gamma(r, hfov, reach, COV, fine_directions(COV)))
    cells = 3600 * math.radians(hfov_deg) / (2 * math.pi)  # an arc holds these to within one
    assert fine == pytest.approx(exact, rel=1.0 / cells)


@pytest.mark.parametrize("seed", range(6))
def test_fine_grid_converges_to_the_limit_for_any_azimuths(seed: int) -> None:
    """Random formations off every grid (overlaps, blind spots, out-of-range UAVs): the
    covered count errs by at most one cell per arc, the intensity sum by quadrature only."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 9))
    r = spherical_to_enu(rng.uniform(5, 17, m), rng.uniform(-np.pi, np.pi, m),
                         rng.uniform(-0.3, 0.3, m))
    sensors = rng.integers(0, 2, m).astype(np.int8)
    hfov, reach = sensor_fov(sensors, S)
    exact = continuous_gamma(r, hfov, reach, COV)
    live = np.linalg.norm(r, axis=1) <= reach
    for n in (360, 3600, 36000):
        g = float(gamma(r, hfov, reach, COV, Directions(n, centred=True)))
        if not live.any():
            assert g == exact == 0.0
            continue
        bound = live.sum() / (n * np.min(hfov[live]) / (2 * np.pi)) + 1e-3 * 3600 / n
        assert g == pytest.approx(exact, rel=bound), n


def test_every_report_formation_within_one_percent_between_360_and_3600(
    result: PlanningResult, settings: PlanSettings
) -> None:
    """Issue 9's target, on every formation of the plan report and the hemispherical draws."""
    forms = [(k, result.formations[k].r, result.formations[k].sensor) for k in VARIANTS]
    forms += [(f"hemi{i}", r, result.formations["alg1"].sensor)
              for i, r in enumerate(result.draws)]
    for name, r, sensor in forms:
        hfov, reach = sensor_fov(sensor, settings)
        g360 = float(gamma(r, hfov, reach, settings.coverage, Directions(360, centred=True)))
        g3600 = float(gamma(r, hfov, reach, settings.coverage, fine_directions(settings.coverage)))
        assert g360 == pytest.approx(g3600, rel=0.01), name
        assert g3600 == pytest.approx(continuous_gamma(r, hfov, reach, settings.coverage),
                                      rel=1e-3), name


def test_the_old_refinement_gain_was_the_36_direction_grid(result: PlanningResult,
                                                           settings: PlanSettings) -> None:
    """The uniform enclosure turned 15 deg puts every field-of-view edge (+- 25 deg) on a
    multiple of 10 deg: +35% Gamma on the paper's grid, nothing on the fine one."""
    f = result.formations["uniform"]
    hfov, reach = sensor_fov(f.sensor, settings)
    turned = _turn(f.r, math.radians(15.0))
    cov = settings.coverage
    paper = [float(gamma(x, hfov, reach, cov, paper_directions(cov))) for x in (f.r, turned)]
    fine = [float(gamma(x, hfov, reach, cov, fine_directions(cov))) for x in (f.r, turned)]
    assert paper[1] > 1.3 * paper[0]
    assert fine[1] == pytest.approx(fine[0], rel=1e-9)
    # and the recommendation does not rest on it: the refined plan's fine Gamma is the
    # uniform enclosure's or more, never a 36-direction artefact
    assert result.figures["refined"].gamma_fine >= result.figures["uniform"].gamma_fine - 1e-9


def test_optimising_on_the_paper_grid_brings_the_artefact_back() -> None:
    """``coverage.optimise_on = "paper"`` reproduces the old recommendation: a refined
    formation 'better' than the uniform enclosure on 36 directions and equal on 3600."""
    from gcs.planning import plan_formation

    s = PlanSettings.model_validate({"coverage": {"optimise_on": "paper"}})
    f = plan_formation(s).figures
    assert f["refined"].gamma > 1.3 * f["uniform"].gamma
    assert f["refined"].gamma_fine == pytest.approx(f["uniform"].gamma_fine, rel=1e-6)
