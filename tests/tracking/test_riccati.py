"""The steady-state prediction against the filter on simulated detections, and the
filter's consistency (a 6-UAV formation, seeded runs)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planning.sensors import facing_yaw
from gcs.tracking import (
    DetectionTracker,
    SensorSchedule,
    nees_interval,
    plan_steady_state,
    position_nees,
    steady_state,
)
from gcs.tracking.synthetic import run, simulate
from infoswarm.domain.plan import Plan, PlanFigures, Slot

from .conftest import SIX, SIX_KINDS

RUNS, DURATION, WARMUP = 12, 16.0, 4.0
DECORRELATED_S = 1.0  # NEES samples this far apart count as independent (chosen)


def _runs(position_sigma: float, sample_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Errors and position covariances after the warm-up, pooled over seeded runs."""
    errs, covs = [], []
    for seed in range(RUNS):
        scen = simulate(SIX, SIX_KINDS, duration_s=DURATION, rng=np.random.default_rng(seed),
                        position_sigma_m=position_sigma, sample_hz=sample_hz,
                        phases_s=[0.0, 0.004, 0.011, 0.019, 0.023, 0.05])
        ok, err, cov = run(scen, DetectionTracker())
        keep = scen.sample_times - scen.sample_times[0] >= WARMUP
        assert ok[keep].all()  # never lost
        errs.append(err[keep])
        covs.append(cov[keep])
    return np.concatenate(errs), np.concatenate(covs)


PHASES = [0.0, 0.004, 0.011, 0.019, 0.023, 0.05]


@pytest.mark.parametrize("position_sigma", [0.0, 0.5])
def test_prediction_matches_the_filters_rmse_and_the_filter_is_consistent(
    position_sigma: float,
) -> None:
    """Sampled at 9.7 Hz (unrelated to the 0.1 s hyperperiod), the RMSE over 12 runs of
    16 s equals the predicted time-averaged sigma within 10%; the mean NEES of samples 1 s
    apart lies in its 95% chi-square interval (with 0.5 m of UAV position error too)."""
    err, cov = _runs(position_sigma, 9.7)
    pred = steady_state(SIX, SIX_KINDS, position_sigma_m=position_sigma, phases_s=PHASES)
    rmse = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    assert rmse == pytest.approx(pred.sigma_m, rel=0.10), (rmse, pred)
    # the filter's own covariance agrees with the prediction too
    assert np.sqrt(np.mean(np.trace(cov, axis1=1, axis2=2))) == pytest.approx(pred.sigma_m,
                                                                            rel=0.05)
    step = round(DECORRELATED_S * 9.7)
    nees = np.array([position_nees(e, c) for e, c in zip(err[::step], cov[::step], strict=True)])
    lo, hi = nees_interval(len(nees))
    assert lo <= float(np.mean(nees)) <= hi, (np.mean(nees), lo, hi, len(nees))


def test_sampled_just_after_the_updates_it_is_the_after_update_figure() -> None:
    """Samples at 10 Hz fall on the LiDAR's and cameras' firing times, i.e. just after an
    update (all sensors in phase): then the after-update figure is the one that fits."""
    errs = []
    for seed in range(6):
        scen = simulate(SIX, SIX_KINDS, duration_s=DURATION, rng=np.random.default_rng(50 + seed),
                        sample_hz=10.0, schedule=SensorSchedule(detection_probability=1.0))
        ok, err, _ = run(scen, DetectionTracker())
        assert ok[20:].all()
        errs.append(err[scen.sample_times - scen.sample_times[0] >= WARMUP])
    e = np.concatenate(errs)
    rmse = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    pred = steady_state(SIX, SIX_KINDS, schedule=SensorSchedule(detection_probability=1.0))
    assert rmse == pytest.approx(pred.sigma_after_update_m, rel=0.12)
    assert pred.sigma_after_update_m < pred.sigma_m


def test_the_fixed_point_is_converged() -> None:
    """Iterating 10^4 times tighter does not move the prediction."""
    pred = steady_state(SIX, SIX_KINDS, phases_s=PHASES)
    assert pred.hyperperiod_s == pytest.approx(0.1)
    slow = steady_state(SIX, SIX_KINDS, phases_s=PHASES, tol=1e-14)
    np.testing.assert_allclose(pred.mean_covariance, slow.mean_covariance, rtol=1e-6)
    assert slow.periods > pred.periods
    assert pred.sigma_after_update_m < pred.sigma_m


def test_more_information_predicts_less_error() -> None:
    base = steady_state(SIX, SIX_KINDS).sigma_m
    assert steady_state(SIX, SIX_KINDS, position_sigma_m=0.5).sigma_m > base
    assert steady_state(SIX[:3], SIX_KINDS[:3]).sigma_m > base
    assert steady_state(SIX, SIX_KINDS, accel_psd=1.0).sigma_m > base
    assert steady_state(SIX, SIX_KINDS, schedule=SensorSchedule(camera_hz=60.0)).sigma_m < base
    # half the detection probability: the information rate halves
    half = steady_state(SIX, SIX_KINDS, schedule=SensorSchedule(detection_probability=0.475))
    assert half.sigma_m > base


def test_from_a_plan() -> None:
    slots = tuple(Slot(index=i, sensor=k, offset=tuple(float(c) for c in SIX[i]))
                  for i, k in enumerate(SIX_KINDS))
    plan = Plan(plan_id="t", created_unix=0.0, variant="ring", target=(0.0, 0.0, 0.0),
                slots=slots, edges=tuple((i, i + 1) for i in range(5)), leader=0,
                figures=PlanFigures(logdet_f=0.0, objective_j=0.0, gamma=0.0, sinr_mean_db=None,
                                    sinr_min_db=None, sinr_floor_met=True))
    assert plan_steady_state(plan).sigma_m == pytest.approx(steady_state(SIX, SIX_KINDS).sigma_m)
    assert facing_yaw(SIX).shape == (6,)


def test_rejects_mismatched_input() -> None:
    with pytest.raises(ValueError, match="one sensor kind per offset"):
        steady_state(SIX, SIX_KINDS[:3])


def test_nees_interval_covers_its_probability() -> None:
    """The mean of n chi2(3) draws falls inside the 95% interval ~95% of the time."""
    rng = np.random.default_rng(0)
    lo, hi = nees_interval(50)
    means = rng.chisquare(3, size=(4000, 50)).mean(axis=1)
    inside = float(np.mean((means >= lo) & (means <= hi)))
    assert 0.935 <= inside <= 0.965
    with pytest.raises(ValueError, match="n must"):
        nees_interval(0)
