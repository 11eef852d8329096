"""Measurement Jacobians against central finite differences; the flip leaves F unchanged."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from gcs.planning.formation import flip
from gcs.planning.grid import spherical_to_enu
from gcs.planning.sensors import (
    CAMERA,
    LIDAR,
    camera_jacobian,
    camera_measurement,
    camera_model,
    facing_yaw,
    fisher,
    lidar_jacobian,
    lidar_measurement,
    lidar_model,
    logdet,
    prior_information,
    whitened_jacobians,
)
from gcs.planning.settings import CameraSettings, LidarSettings

STEP = 1e-5  # m; central differences are O(h^2) accurate


def random_uavs(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.uniform(4.0, 15.0, n)
    az = rng.uniform(-np.pi, np.pi, n)
    el = np.radians(rng.uniform(-30.0, 30.0, n))
    return spherical_to_enu(d, az, el)


def central_difference(
    h: Callable[[np.ndarray], np.ndarray], target: np.ndarray, wrap_row: int | None = None
) -> np.ndarray:
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = STEP
        diff = h(target + e) - h(target - e)
        if wrap_row is not None:  # an angle: +-pi jumps are not derivatives
            diff[..., wrap_row] = np.angle(np.exp(1j * diff[..., wrap_row]))
        cols.append(diff / (2 * STEP))
    return np.stack(cols, axis=-1)


def test_camera_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(1)
    cam = CameraSettings()
    uav = random_uavs(rng, 200)
    yaw = facing_yaw(uav)  # the yaw belongs to the UAV: fixed while the target moves
    target = rng.normal(0.0, 0.5, (200, 3))  # off the optical axis, as a real target is
    numeric = central_difference(lambda t: camera_measurement(t, uav, yaw, cam), target)
    analytic = camera_jacobian(target, uav, yaw, cam)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-6 * np.abs(analytic).max())


def test_lidar_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(2)
    uav = random_uavs(rng, 200)
    target = rng.normal(0.0, 0.5, (200, 3))
    yaw = facing_yaw(uav) + rng.normal(0.0, 0.3, 200)  # the sensor need not face the target
    numeric = central_difference(lambda t: lidar_measurement(t, uav, yaw), target, wrap_row=1)
    analytic = lidar_jacobian(target, uav)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-9)


def test_one_uav_unbatched_and_both_at_once_are_the_batched_functions() -> None:
    """What the tracker calls (one detection: ``(3,)`` positions, a float yaw, h and J at
    once) is, row for row, the batched measurement and Jacobian the planner uses."""
    rng = np.random.default_rng(3)
    cam = CameraSettings()
    uav = random_uavs(rng, 20)
    target = rng.normal(0.0, 0.5, (20, 3))
    yaw = facing_yaw(uav) + rng.normal(0.0, 0.1, 20)
    batched = {
        "camera": (camera_measurement(target, uav, yaw, cam),
                   camera_jacobian(target, uav, yaw, cam)),
        "lidar": (lidar_measurement(target, uav, yaw), lidar_jacobian(target, uav)),
    }
    for i in range(20):
        one = {"camera": camera_model(target[i], uav[i], float(yaw[i]), cam),
               "lidar": lidar_model(target[i], uav[i], float(yaw[i]))}
        for kind, (h, j) in one.items():
            assert h.shape == batched[kind][0].shape[1:] and j.shape == batched[kind][1].shape[1:]
            np.testing.assert_allclose(h, batched[kind][0][i], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(j, batched[kind][1][i], rtol=1e-12, atol=1e-15)
    both = camera_model(target, uav, yaw, cam)  # and batched, both at once
    np.testing.assert_array_equal(both[0], batched["camera"][0])
    np.testing.assert_array_equal(both[1], batched["camera"][1])


def test_lidar_reads_in_its_own_frame() -> None:
    """Facing the target: azimuth 0; a target to the left: positive azimuth; above: el > 0."""
    uav = np.array([[10.0, 0.0, 0.0]])
    yaw = np.array([np.pi])  # facing -x, at the target
    ahead = lidar_measurement(np.array([[0.0, 0.0, 0.0]]), uav, yaw)[0]
    np.testing.assert_allclose(ahead, [10.0, 0.0, 0.0], atol=1e-12)
    left = lidar_measurement(np.array([[0.0, -1.0, 1.0]]), uav, yaw)[0]  # -y is left of -x
    assert left[1] == pytest.approx(np.arctan2(1.0, 10.0))
    assert left[2] == pytest.approx(np.arctan2(1.0, np.hypot(10.0, 1.0)))


def test_camera_jacobian_is_the_papers_o_cam_on_axis() -> None:
    """With the target on the optical axis the Jacobian is the paper's O_cam (eq. csdh...)."""
    cam = CameraSettings()
    r = spherical_to_enu(np.array([7.0]), np.array([0.7]), np.radians([15.0]))
    yaw = facing_yaw(r)[0]
    rx, ry, rz = r[0]
    z = np.cos(yaw) * rx + np.sin(yaw) * ry  # the paper's Z_i (negative: behind its axis)
    paper = np.array([[-cam.fx * ry / z**2, cam.fx * rx / z**2, 0.0],
                      [-cam.fy * np.cos(yaw) * rz / z**2, -cam.fy * np.sin(yaw) * rz / z**2,
                       cam.fy / z]])
    ours = camera_jacobian(np.zeros((1, 3)), r, facing_yaw(r), cam)[0]
    np.testing.assert_allclose(ours, paper, rtol=1e-12)


@pytest.mark.parametrize("sensor", [CAMERA, LIDAR])
def test_flip_leaves_log_det_unchanged(sensor: int) -> None:
    rng = np.random.default_rng(3 + sensor)
    cam, lid = CameraSettings(), LidarSettings()
    f0 = prior_information(5.0)
    for _ in range(50):
        m = int(rng.integers(1, 12))
        r = random_uavs(rng, m)
        kinds = np.full(m, sensor, dtype=np.int8)
        pattern = rng.random(m) < 0.5
        before = fisher(whitened_jacobians(r, kinds, cam, lid))
        after = fisher(whitened_jacobians(flip(r, pattern), kinds, cam, lid))
        np.testing.assert_allclose(after, before, rtol=1e-9, atol=1e-9 * np.abs(before).max())
        ld0, ld1 = logdet(f0 + before.sum(0)), logdet(f0 + after.sum(0))
        assert abs(ld1 - ld0) <= 1e-9 * abs(ld0)


def test_ground_flip_changes_camera_information() -> None:
    """The ground flip (el kept) is not a symmetry of F: the planner must report the change."""
    cam, lid = CameraSettings(), LidarSettings()
    r = spherical_to_enu(np.array([6.0]), np.array([0.3]), np.radians([20.0]))
    kinds = np.array([CAMERA], dtype=np.int8)
    a = fisher(whitened_jacobians(r, kinds, cam, lid))[0]
    b = fisher(whitened_jacobians(flip(r, np.array([True]), ground=True), kinds, cam, lid))[0]
    assert not np.allclose(a, b, rtol=1e-3)


def test_lidar_noise_reads_degrees() -> None:
    """Spec: the angular Q_lidar entries are deg^2; the range row is in m^2."""
    from gcs.planning.sensors import lidar_noise

    q = lidar_noise(LidarSettings())
    assert q[0, 0] == pytest.approx(0.1)
    assert q[1, 1] == pytest.approx(0.02 * (np.pi / 180) ** 2)
    assert q[2, 2] == pytest.approx(0.015 * (np.pi / 180) ** 2)
