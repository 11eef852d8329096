"""Tracking figures from a synthetic log with known errors: RMSE, NEES and its interval."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from gcs.missionlog import LogKind, LogRecord
from gcs.perception_summary import (
    PerceptionFigures,
    UavPerception,
    integrated_autocorrelation,
    perception_figures,
    perception_rows,
    perception_verdict,
)
from gcs.tracking.nees import nees_interval

T0 = 1_765_000_000.0


def flight(errors: np.ndarray, cov: np.ndarray, predicted: float | None = 0.01,
           detections: dict[int, list[float]] | None = None) -> list[LogRecord]:
    """A target moving at 0.5 m/s east; estimates at 20 Hz with the given errors."""
    recs = [LogRecord(T0, LogKind.PLAN, {"plan": {"figures": {"predicted_sigma_m": predicted}}}),
            LogRecord(T0, LogKind.EVENT, {"phase": "track", "reason": ""})]
    n = len(errors)
    for k in range(0, n + 20, 2):  # truth at 10 Hz, beyond the last estimate
        t = T0 + 0.05 * k
        recs.append(LogRecord(t, LogKind.TRUTH, {"stamp": t, "position": [0.5 * (t - T0), 0, 0]}))
    for k in range(n):
        t = T0 + 0.05 * k + 0.025  # between truth samples: interpolation is exercised
        body: dict[str, Any] = {"stamp": t, "position": list(np.array([0.5 * (t - T0), 0, 0])
                                                           + errors[k]),
                                "position_covariance": cov.tolist(), "status": "tracking"}
        recs.append(LogRecord(t, LogKind.TRACK, body))
    for uid, stamps in (detections or {}).items():
        recs += [LogRecord(t, LogKind.DETECTION, {"uav_id": uid, "exposure_unix": t})
                 for t in stamps]
    recs.append(LogRecord(T0 + 0.05 * n + 0.5, LogKind.EVENT, {"phase": "land", "reason": ""}))
    recs.sort(key=lambda r: r.t)
    return recs


def test_independent_errors_are_consistent_and_give_their_rmse() -> None:
    rng = np.random.default_rng(3)
    cov = np.diag([1e-4, 4e-4, 9e-4])
    e = rng.multivariate_normal(np.zeros(3), cov, 4000)
    f = perception_figures(flight(e, cov))
    assert f.rmse_m == pytest.approx(math.sqrt(np.trace(cov)), rel=0.03)
    assert f.nees_mean == pytest.approx(3.0, rel=0.05)
    assert f.nees_consistent is True
    assert f.nees_n_eff == pytest.approx(4000, rel=0.1)
    assert f.rmse_over_predicted == pytest.approx(f.rmse_m / 0.01)


def test_an_overconfident_filter_is_not_consistent() -> None:
    rng = np.random.default_rng(4)
    cov = np.eye(3) * 1e-4
    e = rng.multivariate_normal(np.zeros(3), 4 * cov, 2000)  # errors twice the claimed sigma
    f = perception_figures(flight(e, cov))
    assert f.nees_mean == pytest.approx(12.0, rel=0.1)
    assert f.nees_consistent is False


def test_correlated_errors_widen_the_interval() -> None:
    rng = np.random.default_rng(5)
    cov = np.eye(3) * 1e-4
    a, n = 0.95, 4000
    e = np.zeros((n, 3))
    e[0] = rng.multivariate_normal(np.zeros(3), cov)
    for k in range(1, n):  # AR(1) with the same stationary covariance
        e[k] = a * e[k - 1] + math.sqrt(1 - a * a) * rng.multivariate_normal(np.zeros(3), cov)
    f = perception_figures(flight(e, cov))
    assert f.nees_n_eff is not None and f.nees_n_eff < n / 10
    lo, hi = nees_interval(n)
    assert f.nees_interval is not None
    assert f.nees_interval[0] < lo and f.nees_interval[1] > hi


def test_integrated_autocorrelation_of_white_noise_is_one() -> None:
    x = np.random.default_rng(6).normal(size=5000)
    assert integrated_autocorrelation(x) == pytest.approx(1.0, abs=0.15)


def test_per_uav_seen_fraction_and_rate() -> None:
    cov = np.eye(3) * 1e-4
    e = np.zeros((200, 3))  # 10 s of estimates
    steady = [T0 + k / 30 for k in range(300)]  # 30 Hz for the whole 10 s
    half = [t for t in steady if t < T0 + 5.0]  # sees only the first half
    f = perception_figures(flight(e, cov, detections={1: steady, 2: half}))
    assert f.uavs[1].seen_fraction == pytest.approx(1.0, abs=0.03)
    assert f.uavs[2].seen_fraction == pytest.approx(0.5, abs=0.03)
    assert f.uavs[1].detections_per_s == pytest.approx(30.0, rel=0.03)
    assert f.rmse_m == pytest.approx(0.0, abs=1e-12)


def test_no_track_phase_gives_no_figures() -> None:
    f = perception_figures([LogRecord(T0, LogKind.EVENT, {"phase": "plan", "reason": ""})])
    assert f.rmse_m is None and f.nees_mean is None


def test_the_verdict_fails_what_an_operator_would() -> None:
    from gcs.perception_summary import PerceptionFigures, perception_verdict

    assert perception_verdict(PerceptionFigures()) == []  # another target source: no say
    assert "never tracked" in perception_verdict(PerceptionFigures(track_records=5))[0]
    good = PerceptionFigures(track_records=10, estimates=10, rmse_m=0.014,
                             predicted_sigma_m=0.01, nees_mean=3.1, nees_interval=(2.5, 3.5),
                             nees_consistent=True, nees_interval_verdict=(2.2, 3.9))
    assert perception_verdict(good) == []
    from dataclasses import replace as dc_replace

    assert "RMSE" in perception_verdict(dc_replace(good, rmse_m=0.016))[0]
    assert "lost 1" in perception_verdict(dc_replace(good, track_losses=1))[0]
    assert perception_verdict(dc_replace(good, nees_mean=1.5, nees_consistent=False)) == []
    assert "overconfident" in perception_verdict(dc_replace(good, nees_mean=4.0))[0]


def test_a_flown_plan_keeps_its_fov_margin_under_a_partial_table() -> None:
    from gcs.settings import GroundSettings

    g = GroundSettings.model_validate({"plan": {"grid": {"d_min_m": 6.0},
                                                "allocation": {"n_max": 6}}})
    assert g.plan.grid.fov_margin_deg == 5.0 and g.plan.allocation.n_max == 6
    assert GroundSettings.model_validate(
        {"plan": {"grid": {"fov_margin_deg": 0.0}}}).plan.grid.fov_margin_deg == 0.0


def test_losses_count_over_every_track_stretch() -> None:
    cov = np.eye(3) * 1e-4
    recs = flight(np.zeros((100, 3)), cov)
    end = max(r.t for r in recs)
    recs += [LogRecord(end + 1, LogKind.EVENT, {"phase": "track", "reason": "again"}),
             LogRecord(end + 2, LogKind.TRACK, {"stamp": end + 2, "status": "lost"}),
             LogRecord(end + 3, LogKind.EVENT, {"phase": "land", "reason": ""}),
             LogRecord(end + 4, LogKind.TRACK, {"stamp": end + 4, "status": "lost"})]
    assert perception_figures(recs).track_losses == 1  # the one while landing does not count


def fusion(t: float, late: int, accepted: int, gated: int = 0) -> LogRecord:
    return LogRecord(t, LogKind.FUSION, {"accepted": accepted, "started": 1, "late": late,
                                          "gated": gated, "unusable": 0, "held": 2,
                                          "reordered": 0, "lost": 0, "reorder_window_s": 0.2})


def test_detections_dropped_late_are_counted_over_the_track_phase_and_told() -> None:
    """The fusion's counts are differenced over the track phase (what came before it, in
    the formation, is not its); a verdict on the RMSE says how many came too late."""
    cov = np.eye(3) * 4e-4  # the filter's own sigma: consistent with the errors
    e = np.full((400, 3), 0.02)  # 3.5 cm off: over 1.5x the predicted 1 cm
    stamps = [T0 + 0.1 * k for k in range(200)]
    recs = flight(e, cov, detections={1: stamps})
    for r in recs:  # each detection received 150 ms after its exposure
        if r.kind is LogKind.DETECTION:
            r.body["exposure_unix"] = r.t - 0.150
    recs += [fusion(T0 - 5.0, late=7, accepted=100),  # in the formation phase
             fusion(T0 - 0.5, late=10, accepted=200),  # the last before tracking
             fusion(T0 + 10.0, late=110, accepted=400, gated=5),
             fusion(T0 + 30.0, late=999, accepted=999)]  # after the phase (landing)
    recs.sort(key=lambda r: r.t)
    f = perception_figures(recs)
    assert f.fusion is not None
    assert (f.fusion["late"], f.fusion["accepted"], f.fusion["gated"]) == (100, 200, 5)
    assert f.late_share == pytest.approx(100 / (100 + 200 + 5))
    assert f.latency_p50_ms == pytest.approx(150.0) and f.latency_p99_ms == pytest.approx(150.0)
    [why] = perception_verdict(f)
    assert why.startswith("target RMSE 3.5 cm is over 1.5x the plan's predicted 1.0 cm")
    assert "33% of the detections came later than the fusion's 0.2 s reorder window" in why
    assert "150 ms from exposure to the ground" in why
    rows = dict(perception_rows(f))
    assert rows["detections while tracking: fused / late / outside the gate"] == (
        "200 / 100 (32.8%) / 5")
    assert rows["fused detections' latency, exposure to the ground: p50 / p99"] == "150 / 150 ms"


def test_no_late_detection_adds_nothing_to_the_verdict() -> None:
    cov = np.eye(3) * 4e-4  # the filter's own sigma: consistent with the errors
    recs = flight(np.full((400, 3), 0.02), cov)
    recs += [fusion(T0 - 0.5, late=3, accepted=10), fusion(T0 + 10.0, late=3, accepted=400)]
    recs.sort(key=lambda r: r.t)
    f = perception_figures(recs)
    assert f.late_share == 0.0
    [why] = perception_verdict(f)
    assert why.endswith("predicted 1.0 cm")
    assert perception_figures(flight(np.full((400, 3), 0.02), cov)).fusion is None  # an old log


def test_a_large_swarms_sight_of_the_target_is_a_row_per_sensor_and_the_uavs_to_look_at(
) -> None:
    """40 cameras and 8 LiDARs: a row per kind with its spread; UAV 7 saw the target half
    the time and UAV 30 at a third of the cameras' rate, so each has its row, the worst
    first; within the size, a row per UAV as before."""
    uavs = {u: UavPerception(1.0 if u != 7 else 0.5, 28.0 + 0.01 * u, 100) for u in range(40)}
    uavs[30] = UavPerception(0.97, 9.0, 100)
    uavs.update({u: UavPerception(0.99, 9.5, 100) for u in range(40, 48)})
    sensors = {u: "camera" if u < 40 else "lidar" for u in range(48)}
    f = PerceptionFigures(track_records=1, uavs=uavs)
    rows = perception_rows(f, sensors, per_uav_up_to=12)
    sight = [r for r in rows if "saw the target" in r[0]]
    assert sight == [
        ("40 camera UAVs saw the target",
         "50-100% of the time (median 100%), 9.0-28.4 detections/s (median 28.2)"),
        ("8 lidar UAVs saw the target",
         "99-99% of the time (median 99%), 9.5-9.5 detections/s (median 9.5)"),
        ("UAV 7 saw the target", "50% of the time, 28.1 detections/s"),
        ("UAV 30 saw the target", "97% of the time, 9.0 detections/s"),
    ]
    capped = perception_rows(f, sensors, per_uav_up_to=1)
    assert ("UAV 30 saw the target", "97% of the time, 9.0 detections/s") not in capped
    assert dict(capped)["more UAVs that saw the target little"] == "30"
    assert len([r for r in perception_rows(f) if "saw the target" in r[0]]) == 48
    assert perception_rows(PerceptionFigures(track_records=0, uavs=uavs), sensors, 12) == []
