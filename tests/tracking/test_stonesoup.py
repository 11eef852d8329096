"""The EKF against an independent implementation: Stone Soup's ExtendedKalmanFilter.

Conventions. Stone Soup's state is ``[x, vx, y, vy, z, vz]`` (ours ``[x, y, z, vx, vy,
vz]``): the state and covariance are permuted explicitly. Its
``CartesianToElevationBearingRange`` measures ``(elevation, bearing, range)`` in that
order, bearing ``atan2(dy, dx)`` from the x axis of the *world* (no rotation offset here),
elevation ``asin(dz / r)``, about ``translation_offset`` (the sensor position). Ours is
``(range, azimuth, elevation)`` with the azimuth from the sensor's yaw: so its bearing is
our azimuth plus the yaw (wrapped), its elevation ours, its range ours, and its noise
``diag(s_el^2, s_az^2, s_r^2)``. Its Jacobian is numerical, so the tolerance is 1e-5
relative on the estimate and the covariance (ours is analytic; Stone Soup 1.9 lands at
1.1e-6, earlier releases under 1e-6; a modelling difference shows at 1e-3 and more).
"""

from __future__ import annotations

from datetime import datetime, timedelta

import numpy as np
import pytest
from stonesoup.models.measurement.nonlinear import CartesianToElevationBearingRange
from stonesoup.models.transition.linear import (
    CombinedLinearGaussianTransitionModel,
    ConstantVelocity,
)
from stonesoup.predictor.kalman import ExtendedKalmanPredictor
from stonesoup.types.array import CovarianceMatrix, StateVector
from stonesoup.types.detection import Detection as SSDetection
from stonesoup.types.hypothesis import SingleHypothesis
from stonesoup.types.state import GaussianState
from stonesoup.updater.kalman import ExtendedKalmanUpdater

from gcs.planning.sensors import wrap_angle
from gcs.planning.settings import CameraSettings
from gcs.tracking.fusion import NO_TRACK, Fuser, Outcome
from gcs.tracking.settings import FusionSettings
from gcs.tracking.synthetic import simulate
from infoswarm.domain.plan import Sensor

from .conftest import ring

OURS_TO_SS = [0, 3, 1, 4, 2, 5]  # ss index k holds our state OURS_TO_SS[k]


def _to_ss(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i = np.array(OURS_TO_SS)
    return x[i], p[np.ix_(i, i)]


@pytest.mark.parametrize("pose_sigma", [0.0, 0.3])
def test_lidar_sequence_matches_stone_soup(pose_sigma: float) -> None:
    q = 0.05
    settings = FusionSettings(accel_psd=q, gate_probability=0.999999)
    fuser = Fuser(settings, CameraSettings())
    # two LiDARs on opposite sides and one above-ish, the target manoeuvring
    scen = simulate(ring(3, radius=8.0, height=3.0), [Sensor.LIDAR] * 3, duration_s=6.0,
                    rng=np.random.default_rng(7), accel_psd=q, position_sigma_m=pose_sigma,
                    phases_s=[0.0, 0.031, 0.067])
    dets = scen.detections
    state, outcome = fuser.apply(NO_TRACK, dets[0])
    assert outcome is Outcome.STARTED and state.x is not None and state.p is not None
    x0, p0 = _to_ss(state.x, state.p)
    predictor = ExtendedKalmanPredictor(
        CombinedLinearGaussianTransitionModel([ConstantVelocity(q)] * 3))
    updater = ExtendedKalmanUpdater(measurement_model=None)
    epoch = datetime(2026, 1, 1)

    def when(t: float) -> datetime:
        return epoch + timedelta(seconds=t - dets[0].exposure_unix)

    ss_state = GaussianState(StateVector(x0), CovarianceMatrix(p0),
                             timestamp=when(dets[0].exposure_unix))
    for det in dets[1:]:
        state, outcome = fuser.apply(state, det)
        assert outcome is Outcome.ACCEPTED
        z = det.measurement.vector()
        r = det.measurement.noise()
        pos = det.pose.position_array()
        model = CartesianToElevationBearingRange(
            ndim_state=6, mapping=(0, 2, 4),
            noise_covar=CovarianceMatrix(np.diag([r[2, 2], r[1, 1], r[0, 0]])),
            translation_offset=StateVector(pos))
        bearing = float(wrap_angle(np.array(z[1] + det.pose.yaw_rad)))
        meas = SSDetection(StateVector([z[2], bearing, z[0]]),
                           timestamp=when(det.exposure_unix), measurement_model=model)
        pred = predictor.predict(ss_state, timestamp=meas.timestamp)
        if pose_sigma > 0:
            # Q_eff = R + sigma^2 J J^T, J from Stone Soup's own (numerical) Jacobian
            j = model.jacobian(pred)[:, [0, 2, 4]]
            model = CartesianToElevationBearingRange(
                ndim_state=6, mapping=(0, 2, 4),
                noise_covar=CovarianceMatrix(model.noise_covar + pose_sigma**2 * j @ j.T),
                translation_offset=StateVector(pos))
            meas = SSDetection(meas.state_vector, timestamp=meas.timestamp,
                               measurement_model=model)
        ss_state = updater.update(SingleHypothesis(pred, meas))
    assert state.x is not None and state.p is not None
    ours_x, ours_p = _to_ss(state.x, state.p)
    theirs_x = np.asarray(ss_state.state_vector, dtype=float).ravel()
    theirs_p = np.asarray(ss_state.covar, dtype=float)
    assert len(dets) > 150
    # the estimate within 1e-5 of its own standard deviation, the covariance within 1e-5
    sd = np.sqrt(np.diag(theirs_p))
    assert np.max(np.abs(ours_x - theirs_x) / sd) < 1e-5, (ours_x - theirs_x) / sd
    rel = np.abs(ours_p - theirs_p) / np.sqrt(np.outer(np.diag(theirs_p), np.diag(theirs_p)))
    assert np.max(rel) < 1e-5, np.max(rel)
