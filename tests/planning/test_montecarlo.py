"""The single-scan Monte Carlo: Gauss-Newton against the linear-Gaussian closed form, the
empirical covariance against F^-1, the rankings against scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from gcs.planning import PlanningResult, PlanSettings
from gcs.planning.montecarlo import (
    Subject,
    _Model,
    _scans,
    kendall,
    ranking,
    scan_check,
    solve_scans,
    spearman,
)
from gcs.planning.paper_figures import inflated
from gcs.planning.sensors import fisher, prior_information, whitened_jacobians
from gcs.planning.settings import PriorSettings


def subject(result: PlanningResult, name: str) -> Subject:
    f = result.formations[name]
    return Subject(name, f.r, f.sensor)


def information(x: Subject, s: PlanSettings) -> np.ndarray:
    return prior_information(s.prior.sigma_m) + fisher(
        whitened_jacobians(x.r, x.sensor, s.sensors.camera, s.sensors.lidar)).sum(axis=0)


def test_gauss_newton_is_the_linear_gaussian_closed_form_where_the_model_is_linear(
    result: PlanningResult, settings: PlanSettings
) -> None:
    """With Q scaled by 1e-4 and a 0.2 mm prior the errors are ~0.1 mm at 6 m: the models'
    curvature moves the MAP by a relative |y| / d ~ 2e-5 there, and the MAP is the
    information-form solution about the truth, y = F^-1 (F0 m + sum_i A_i^T W_i (z_i -
    h_i(0))). At the default noise the two differ by ~1e-3 relative: that is the
    nonlinearity, and the test sees it (so it can fail)."""
    s = inflated(settings, 1e-4).model_copy(update={"prior": PriorSettings(sigma_m=2e-4)})
    x = subject(result, "alg1")
    scans = _scans([x], s, 300, np.random.default_rng(4))
    model = _Model(s)
    y, _, ok, _ = solve_scans(model, scans, s.scan_check)
    assert ok.all()
    # the closed form, from the same measurements, with the Jacobians at the truth
    zero = np.zeros((scans.m.shape[0], 3))
    _, e_cam, e_lid = model.residuals(zero, scans)  # whitened z - h(0)
    a = whitened_jacobians(x.r, x.sensor, s.sensors.camera, s.sensors.lidar)  # (M, 3, 3)
    order = np.argsort(x.sensor, kind="stable")  # the scans hold cameras first
    a = a[order]
    n_cam = e_cam.shape[1]
    a_cam = a[:n_cam, :2]
    rhs = (prior_information(s.prior.sigma_m) @ scans.m.T).T
    rhs += np.einsum("cki,sck->si", a_cam, e_cam) + np.einsum("lki,slk->si", a[n_cam:], e_lid)
    y_lin = np.linalg.solve(information(x, s), rhs.T).T
    err = np.linalg.norm(y - y_lin, axis=1) / np.linalg.norm(y_lin, axis=1)
    assert np.max(err) < 2e-4


def test_empirical_covariance_reaches_the_cramer_rao_bound(
    result: PlanningResult, settings: PlanSettings
) -> None:
    """Cameras at 6 m with pixel noise: the CRB is tight, so F^1/2 C F^1/2 = I to Monte
    Carlo noise (sd of a diagonal entry sqrt(2 / S) = 0.022 at S = 4000)."""
    x = subject(result, "refined")
    c = settings.scan_check.model_copy(update={"scans": 4000, "bootstrap": 50})
    (row,) = scan_check([x], settings, c)
    assert row.unconverged == 0
    assert row.rmse_ratio == pytest.approx(1.0, abs=0.05)
    assert row.empirical_logdet == pytest.approx(-row.logdet_f, abs=4 * row.empirical_logdet_se)
    scans = _scans([x], settings, 4000, np.random.default_rng([c.seed, 9]))
    y, _, _, _ = solve_scans(_Model(settings), scans, c)
    cov = y.T @ y / y.shape[0]
    root = np.linalg.cholesky(information(x, settings))
    whitened = root.T @ cov @ root
    assert np.allclose(whitened, np.eye(3), atol=0.12), whitened


def test_every_formation_within_ten_percent_and_the_second_start_is_needed(
    result: PlanningResult, settings: PlanSettings
) -> None:
    """The targets of issue 9 on the report's named formations; starts from a 5 m prior
    draw fall behind some camera at 6 m, so the measurements' own fix is used there."""
    subs = [subject(result, k) for k in ("alg1", "alg2_exact", "ground", "uniform",
                                         "refined")]
    subs += [Subject(f"hemispherical_{i}", r, result.formations["alg1"].sensor)
             for i, r in enumerate(result.draws[:10])]
    c = settings.scan_check.model_copy(update={"scans": 500, "bootstrap": 50})
    rows = scan_check(subs, settings, c)
    for r in rows:
        assert abs(r.rmse_ratio - 1) <= 0.10, r
        assert r.unconverged == 0
    scans = _scans(subs[:1], settings, 500, np.random.default_rng(1))
    _, _, ok, second = solve_scans(_Model(settings), scans, c)
    assert ok.all() and second > 0
    rk = ranking(rows)
    assert rk.spearman_logdet > 0.9


@pytest.mark.parametrize("seed", range(4))
def test_rank_correlations_match_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=40)
    b = a + rng.normal(size=40)
    b[:5] = b[5]  # ties
    assert spearman(a, b) == pytest.approx(stats.spearmanr(a, b).statistic, abs=1e-12)
    assert kendall(a, b) == pytest.approx(stats.kendalltau(a, b).statistic, abs=1e-12)
