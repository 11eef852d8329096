"""The constant-velocity Kalman filter: consistent, converging, and refusing bad input."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.tracker import ConstantVelocityKF, ExternalTrack, cv_process_noise
from infoswarm.domain.estimate import TrackEstimate


def test_process_noise_matches_the_integral_of_the_model() -> None:
    # Q(dt) = int_0^dt F(s) G q G^T F(s)^T ds; check by midpoint quadrature.
    dt, q, n = 0.7, 0.3, 20000
    s = (np.arange(n) + 0.5) * dt / n
    acc = np.zeros((2, 2))
    for si in s:
        g = np.array([si, 1.0])
        acc += np.outer(g, g) * q * dt / n
    got = cv_process_noise(dt, q)
    np.testing.assert_allclose(got[[0, 0, 3, 3], [0, 3, 0, 3]].reshape(2, 2), acc, rtol=1e-6)


def test_tracks_a_constant_velocity_target_consistently() -> None:
    rng = np.random.default_rng(3)
    kf = ConstantVelocityKF()
    v = np.array([0.5, 0.3, 0.0])
    sigma = 0.5
    nees = []
    vel_err = []
    for k in range(600):  # 60 s at 10 Hz
        t = 0.1 * k
        truth = np.array([1.0, -2.0, 10.0]) + v * t
        kf.update(t, truth + rng.normal(scale=sigma, size=3), sigma)
        est = kf.estimate(t)
        assert est is not None
        if k > 100:
            err = est.position - truth
            nees.append(float(err @ np.linalg.solve(est.covariance[:3, :3], err)))
            vel_err.append(est.velocity - v)
    # unbiased: the velocity error averages out over the last 50 s
    assert np.linalg.norm(np.mean(vel_err, axis=0)) < 0.05
    # Normalised estimation error squared averages the state dimension (3) if consistent;
    # the filter's q is slightly pessimistic for a truly constant velocity, so allow below.
    assert 1.0 < float(np.mean(nees)) < 4.0


def test_prediction_grows_uncertainty_and_extrapolates() -> None:
    kf = ConstantVelocityKF()
    for k in range(50):
        kf.update(0.1 * k, np.array([0.1 * k, 0.0, 0.0]), 0.1)
    now = kf.estimate(4.9)
    later = kf.estimate(9.9)
    assert now is not None and later is not None
    assert later.position[0] == pytest.approx(9.9, abs=0.05)
    assert later.position_sigma_m > now.position_sigma_m


def test_refuses_non_finite_and_out_of_order_observations() -> None:
    kf = ConstantVelocityKF()
    assert kf.estimate(0.0) is None
    assert kf.update(1.0, np.zeros(3), 0.5)
    assert not kf.update(2.0, np.array([np.nan, 0.0, 0.0]), 0.5)
    assert not kf.update(0.5, np.zeros(3), 0.5)
    assert not kf.update(2.0, np.zeros(3), 0.0)
    assert kf.rejected == 3


def test_external_track_extrapolates_at_constant_velocity() -> None:
    track = ExternalTrack()
    assert track.estimate(0.0) is None
    track.set(TrackEstimate(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0]), np.eye(6)))
    est = track.estimate(2.0)
    assert est is not None
    np.testing.assert_allclose(est.position, [2.0, 0.0, 0.0])
    assert est.covariance[0, 0] > 1.0 + 4.0 - 1e-9
