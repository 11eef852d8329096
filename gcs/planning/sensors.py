"""Measurement functions, their Jacobians and the Fisher information (paper Sec. III-B).

Every function is vectorised over UAVs: positions are ``(n, 3)`` ENU arrays, yaws ``(n,)``.
Jacobians are taken with respect to the *target* position, as in the paper, and evaluated
wherever the caller puts the target (the planner uses the predicted target; tests move it
off the optical axis to check the Jacobians against central finite differences).

Camera (pinhole, optical axis along the yaw, pitch 0, image x right, y down): the target in
the camera frame is ``c = R (p_t - p_i)`` with rows ``right = (sin yaw, -cos yaw, 0)``,
``down = (0, 0, -1)``, ``axis = (cos yaw, sin yaw, 0)``; ``(u, v) = (fx X / Z + cx,
fy Y / Z + cy)``. This is the paper's ``h_cam`` with its depth sign made physical, and its
Jacobian is the paper's ``O_cam`` (up to a global sign, which the FIM does not see).

LiDAR: range, azimuth and elevation of the target in the sensor's frame (azimuth from the
yaw axis, counter-clockwise; elevation above the horizontal; spec "The perception loop");
Jacobian as the paper's ``O_lidar`` up to the elevation row's sign.

These are the one sensor model of the project: the planner's FIM, the tracker's EKF and
the simulated sensors call the same functions.

The planner stores each candidate's *whitened* Jacobian ``A = Q^-1/2 O``, padded to three
rows (a camera's third row is zero), so that ``F_i = A^T A`` for both sensors and one
batched 3x3 determinant serves every candidate (see :mod:`gcs.planning.allocation`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gcs.planning.settings import CameraSettings, LidarSettings

Array = npt.NDArray[np.float64]

CAMERA = 0
LIDAR = 1
SENSOR_NAMES = ("camera", "lidar")


def facing_yaw(r: Array) -> Array:
    """Yaw that faces the target from offset ``r = p_i - p_t``: atan2(-r_y, -r_x)."""
    return np.arctan2(-r[..., 1], -r[..., 0])


def _camera_axes(yaw: Array) -> tuple[Array, Array, Array]:
    """Image right, image down and optical axis of cameras with these yaws (pitch 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    zero = np.zeros_like(c)
    right = np.stack([s, -c, zero], axis=-1)
    down = np.stack([zero, zero, -np.ones_like(c)], axis=-1)
    axis = np.stack([c, s, zero], axis=-1)
    return right, down, axis


def camera_measurement(target: Array, uav: Array, yaw: Array, cam: CameraSettings) -> Array:
    """Pixel ``(u, v)`` of the target, shape ``(n, 2)``."""
    rel = target - uav
    right, down, axis = _camera_axes(yaw)
    x, y, z = (np.sum(rel * e, axis=-1) for e in (right, down, axis))
    return np.stack([cam.fx * x / z + cam.width_px / 2, cam.fy * y / z + cam.height_px / 2], -1)


def camera_jacobian(target: Array, uav: Array, yaw: Array, cam: CameraSettings) -> Array:
    """d(u, v) / d p_target, shape ``(n, 2, 3)``."""
    rel = target - uav
    right, down, axis = _camera_axes(yaw)
    x, y, z = (np.sum(rel * e, axis=-1)[..., None] for e in (right, down, axis))
    du = cam.fx * (right * z - axis * x) / z**2
    dv = cam.fy * (down * z - axis * y) / z**2
    return np.stack([du, dv], axis=-2)


def wrap_angle(a: Array) -> Array:
    """Angles wrapped to [-pi, pi)."""
    out: Array = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return out


def lidar_measurement(target: Array, uav: Array, yaw: Array) -> Array:
    """Range, azimuth, elevation of the target in the LiDAR's frame, shape ``(n, 3)``.

    With ``rel = p_t - p_i``: range ``|rel|``; azimuth ``atan2(rel_y, rel_x) - yaw`` (from
    the sensor's yaw axis, counter-clockwise, wrapped to [-pi, pi)); elevation
    ``atan2(rel_z, |rel_xy|)`` above the horizontal (pitch 0). Metres and radians."""
    rel = target - uav
    dxy = np.hypot(rel[..., 0], rel[..., 1])
    az = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - yaw)
    return np.stack([np.linalg.norm(rel, axis=-1), az, np.arctan2(rel[..., 2], dxy)], axis=-1)


def lidar_jacobian(target: Array, uav: Array) -> Array:
    """d(range, az, el) / d p_target of :func:`lidar_measurement`, shape ``(n, 3, 3)``.

    The paper's ``O_lidar`` (its elevation row is of ``r = p_i - p_t``, so it has the
    opposite sign; the FIM does not see it). The yaw only shifts the azimuth, so it does
    not enter. With respect to the sensor's position the Jacobian is the negative of this
    one (the measurement depends on ``p_t - p_i`` only), and likewise for the camera."""
    rel = target - uav
    rx, ry, rz = rel[..., 0], rel[..., 1], rel[..., 2]
    dxy2 = rx**2 + ry**2
    dxy = np.sqrt(dxy2)
    d2 = dxy2 + rz**2
    d = np.sqrt(d2)
    zero = np.zeros_like(rx)
    row_d = np.stack([rx / d, ry / d, rz / d], axis=-1)
    row_az = np.stack([-ry / dxy2, rx / dxy2, zero], axis=-1)
    row_el = np.stack([-rz * rx / (dxy * d2), -rz * ry / (dxy * d2), dxy / d2], axis=-1)
    return np.stack([row_d, row_az, row_el], axis=-2)


def camera_noise(cam: CameraSettings) -> Array:
    """Q_cam, px^2."""
    return np.diag([cam.noise_u_px2, cam.noise_v_px2])


def lidar_noise(lidar: LidarSettings) -> Array:
    """Q_lidar in m^2, rad^2, rad^2 (the angular entries are given in deg^2)."""
    deg2 = math.radians(1.0) ** 2
    return np.diag([lidar.noise_range_m2, lidar.noise_azimuth_deg2 * deg2,
                    lidar.noise_elevation_deg2 * deg2])


def whitened_jacobians(
    r: Array, sensor: npt.NDArray[np.int8], cam: CameraSettings, lidar: LidarSettings
) -> Array:
    """``A = Q^-1/2 O`` for each UAV at offset ``r`` facing the target, shape ``(n, 3, 3)``.

    A camera's third row is zero, so ``F_i = A_i^T A_i`` for both sensors.
    """
    n = r.shape[0]
    target = np.zeros((n, 3))
    out = np.zeros((n, 3, 3))
    is_cam = sensor == CAMERA
    if np.any(is_cam):
        o = camera_jacobian(target[is_cam], r[is_cam], facing_yaw(r[is_cam]), cam)
        out[is_cam, :2, :] = o / np.sqrt(np.diag(camera_noise(cam)))[:, None]
    if np.any(~is_cam):
        o = lidar_jacobian(target[~is_cam], r[~is_cam])
        out[~is_cam] = o / np.sqrt(np.diag(lidar_noise(lidar)))[:, None]
    return out


def fisher(a: Array) -> Array:
    """Per-UAV FIM ``F_i = A_i^T A_i`` from whitened Jacobians, shape ``(..., 3, 3)``."""
    out: Array = np.einsum("...ki,...kj->...ij", a, a)
    return out


def prior_information(sigma_m: float) -> Array:
    """F0 = P^-1 for an isotropic predicted covariance of std ``sigma_m``."""
    return np.eye(3) / sigma_m**2


def logdet(f: Array) -> Array:
    """log det of symmetric positive-definite ``(..., 3, 3)`` matrices."""
    sign, value = np.linalg.slogdet(f)
    return np.where(sign > 0, value, -np.inf)
