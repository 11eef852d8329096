"""The filter's steps: the fast update against the textbook one, the prediction against
the position tracker's model, Q_eff against finite differences, the start's inverses."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planning.sensors import (
    camera_measurement,
    camera_ray,
    lidar_measurement,
    lidar_position,
)
from gcs.planning.settings import CameraSettings
from gcs.tracker import cv_process_noise, cv_transition
from gcs.tracking import ekf
from infoswarm.domain.detection import CameraMeasurement, Detection, LidarMeasurement, SensorPose
from infoswarm.domain.plan import Sensor

CAM = CameraSettings()


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return a @ a.T + n * np.eye(n)


def _camera_det(uv: tuple[float, float], pos: tuple[float, float, float], yaw: float,
                sigma: float = 0.0) -> Detection:
    return Detection(uav_id=1, sensor=Sensor.CAMERA, exposure_unix=1.0,
                     measurement=CameraMeasurement(u_px=uv[0], v_px=uv[1],
                                                   covariance=((6.0, 0.0), (0.0, 6.0))),
                     pose=SensorPose(position=pos, yaw_rad=yaw, position_sigma_m=sigma))


def _lidar_det(z: tuple[float, float, float], pos: tuple[float, float, float], yaw: float,
               sigma: float = 0.0) -> Detection:
    cov = ((0.1, 0.0, 0.0), (0.0, 1e-5, 0.0), (0.0, 0.0, 1e-5))
    return Detection(uav_id=2, sensor=Sensor.LIDAR, exposure_unix=1.0,
                     measurement=LidarMeasurement(range_m=z[0], azimuth_rad=z[1],
                                                  elevation_rad=z[2], covariance=cov),
                     pose=SensorPose(position=pos, yaw_rad=yaw, position_sigma_m=sigma))


def test_predict_is_the_position_trackers_model() -> None:
    rng = np.random.default_rng(0)
    for dt in (0.0, 0.01, 0.5, 3.0):
        x, p = rng.standard_normal(6), _random_spd(rng, 6)
        xn, pn = ekf.predict(x, p, dt, 0.07)
        f = cv_transition(dt)
        np.testing.assert_allclose(xn, f @ x, atol=1e-12)
        np.testing.assert_allclose(pn, f @ p @ f.T + cv_process_noise(dt, 0.07) * (dt > 0),
                                   atol=1e-12)


@pytest.mark.parametrize("m", [2, 3])
def test_update_matches_the_textbook_joseph_form(m: int) -> None:
    rng = np.random.default_rng(m)
    for _ in range(50):
        x, p = rng.standard_normal(6), _random_spd(rng, 6)
        obs = ekf.Linearised(rng.standard_normal(m), rng.standard_normal((m, 3)),
                             _random_spd(rng, m))
        pht, sinv, d2 = ekf.innovation(p, obs)
        xa, pa = ekf.update(x, p, obs, pht, sinv)
        xb, pb = ekf.update_reference(x, p, obs)
        np.testing.assert_allclose(xa, xb, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(pa, pb, rtol=1e-9, atol=1e-9)
        h = np.hstack([obs.jacobian, np.zeros((m, 3))])
        sref = h @ p @ h.T + obs.noise
        assert d2 == pytest.approx(obs.residual @ np.linalg.inv(sref) @ obs.residual, rel=1e-9)


def test_pose_error_enters_as_j_pose_sigma_j_pose_t() -> None:
    """R_eff - R equals sigma^2 J_pose J_pose^T with J_pose by central differences in the
    sensor's position (the measurement functions themselves, not the identity J_pose = -J)."""
    target = np.array([0.3, -0.4, 0.5])
    pos, yaw, sigma = np.array([6.0, 1.0, 2.0]), 3.0, 0.4
    cases = [
        (_camera_det((600.0, 400.0), tuple(pos), yaw, sigma),
         lambda u: camera_measurement(target[None], u[None], np.array([yaw]), CAM)[0]),
        (_lidar_det((6.0, 0.1, 0.1), tuple(pos), yaw, sigma),
         lambda u: lidar_measurement(target[None], u[None], np.array([yaw]))[0]),
    ]
    for det, h in cases:
        obs = ekf.linearise(det, target, CAM)
        assert obs is not None
        eps = 1e-6
        jp = np.stack([(h(pos + eps * e) - h(pos - eps * e)) / (2 * eps) for e in np.eye(3)], 1)
        np.testing.assert_allclose(obs.noise - det.measurement.noise(), sigma**2 * jp @ jp.T,
                                   rtol=1e-6, atol=1e-9)


def test_azimuth_residual_is_wrapped() -> None:
    pos, yaw = np.zeros(3), 0.0
    target = np.array([-5.0, 1e-3, 0.0])  # azimuth just below +pi
    z = lidar_measurement(target[None], pos[None], np.array([yaw]))[0]
    det = _lidar_det((float(z[0]), -np.pi + 1e-4, float(z[2])), (0.0, 0.0, 0.0), yaw)
    obs = ekf.linearise(det, target, CAM)
    assert obs is not None
    assert abs(obs.residual[1]) < 1e-3  # not ~2 pi


def test_degenerate_geometry_is_refused() -> None:
    behind = _camera_det((640.0, 360.0), (0.0, 0.0, 0.0), 0.0)
    assert ekf.linearise(behind, np.array([-5.0, 0.0, 0.0]), CAM) is None
    above = _lidar_det((5.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0)
    assert ekf.linearise(above, np.array([0.0, 0.0, 5.0]), CAM) is None


def test_start_inverses_read_the_model_backwards() -> None:
    rng = np.random.default_rng(3)
    uav = rng.uniform(-10, 10, (20, 3))
    yaw = rng.uniform(-np.pi, np.pi, 20)
    ahead = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(20)], 1)
    target = uav + 8 * ahead + rng.uniform(-2, 2, (20, 3))
    z = lidar_measurement(target, uav, yaw)
    np.testing.assert_allclose(lidar_position(z, uav, yaw), target, atol=1e-9)
    uv = camera_measurement(target, uav, yaw, CAM)
    ray = camera_ray(uv, uav, yaw, CAM)
    np.testing.assert_allclose(np.linalg.norm(ray, axis=1), 1.0, atol=1e-12)
    for s in (1.0, 7.0, 30.0):  # every point on the ray projects to the same pixel
        np.testing.assert_allclose(camera_measurement(uav + s * ray, uav, yaw, CAM), uv,
                                   atol=1e-8)
