"""Measurement functions, their Jacobians and the Fisher information (paper Sec. III-B).

Every function is vectorised over UAVs: positions are ``(n, 3)`` ENU arrays, yaws ``(n,)``;
one UAV's ``(3,)`` position with a float yaw gives the unbatched shapes (``(2,)``, ``(2, 3)``),
at about half the cost of a batch of one (the tracker linearises one detection at a time).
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


def _camera_frame(
    target: Array, uav: Array, yaw: Array | float
) -> tuple[Array, Array, Array, Array, Array]:
    """The target in the camera frame ``(X, Y, Z)`` = (right, down, axis) components of
    ``p_t - p_i`` (the rows of :func:`_camera_axes`, written out), and ``cos, sin`` of yaw."""
    rel = target - uav
    c, s = np.cos(yaw), np.sin(yaw)
    rx, ry = rel[..., 0], rel[..., 1]
    return s * rx - c * ry, -rel[..., 2], c * rx + s * ry, c, s


def camera_measurement(target: Array, uav: Array, yaw: Array, cam: CameraSettings) -> Array:
    """Pixel ``(u, v)`` of the target, shape ``(n, 2)``."""
    x, y, z, _, _ = _camera_frame(target, uav, yaw)
    return _pixels(x, y, z, cam)


def _pixels(x: Array, y: Array, z: Array, cam: CameraSettings) -> Array:
    out = np.empty((*np.shape(z), 2))
    out[..., 0] = cam.fx * x / z + cam.width_px / 2
    out[..., 1] = cam.fy * y / z + cam.height_px / 2
    return out


def camera_depth(target: Array, uav: Array, yaw: Array) -> Array:
    """Depth ``Z`` of the target along the optical axis, shape ``(n,)``: a camera sees only
    what has ``Z > 0`` (the pinhole is singular at ``Z = 0``)."""
    out: Array = _camera_frame(target, uav, yaw)[2]
    return out


def camera_jacobian(target: Array, uav: Array, yaw: Array, cam: CameraSettings) -> Array:
    """d(u, v) / d p_target, shape ``(n, 2, 3)``: ``du = fx (right Z - axis X) / Z^2``,
    ``dv = fy (down Z - axis Y) / Z^2``."""
    return _pixels_jacobian(*_camera_frame(target, uav, yaw), cam)


def camera_model(
    target: Array, uav: Array, yaw: Array | float, cam: CameraSettings
) -> tuple[Array, Array]:
    """:func:`camera_measurement` and :func:`camera_jacobian` at once, from one camera
    frame (the tracker's linearisation needs both)."""
    x, y, z, c, s = _camera_frame(target, uav, yaw)
    return _pixels(x, y, z, cam), _pixels_jacobian(x, y, z, c, s, cam)


def _pixels_jacobian(
    x: Array, y: Array, z: Array, c: Array, s: Array, cam: CameraSettings
) -> Array:
    fu, fv = cam.fx / z**2, cam.fy / z**2
    out = np.empty((*np.shape(z), 2, 3))
    out[..., 0, 0] = fu * (s * z - c * x)
    out[..., 0, 1] = fu * (-c * z - s * x)
    out[..., 0, 2] = 0.0
    out[..., 1, 0] = -fv * c * y
    out[..., 1, 1] = -fv * s * y
    out[..., 1, 2] = -fv * z
    return out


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
    return _range_bearing(rel[..., 0], rel[..., 1], rel[..., 2], yaw)


def _range_bearing(rx: Array, ry: Array, rz: Array, yaw: Array | float) -> Array:
    dxy2 = rx * rx + ry * ry
    out = np.empty((*np.shape(rx), 3))
    out[..., 0] = np.sqrt(dxy2 + rz * rz)
    out[..., 1] = wrap_angle(np.arctan2(ry, rx) - yaw)
    out[..., 2] = np.arctan2(rz, np.sqrt(dxy2))
    return out


def lidar_jacobian(target: Array, uav: Array) -> Array:
    """d(range, az, el) / d p_target of :func:`lidar_measurement`, shape ``(n, 3, 3)``.

    The paper's ``O_lidar`` (its elevation row is of ``r = p_i - p_t``, so it has the
    opposite sign; the FIM does not see it). The yaw only shifts the azimuth, so it does
    not enter. With respect to the sensor's position the Jacobian is the negative of this
    one (the measurement depends on ``p_t - p_i`` only), and likewise for the camera."""
    rel = target - uav
    return _range_bearing_jacobian(rel[..., 0], rel[..., 1], rel[..., 2])


def lidar_model(target: Array, uav: Array, yaw: Array | float) -> tuple[Array, Array]:
    """:func:`lidar_measurement` and :func:`lidar_jacobian` at once, from one offset."""
    rel = target - uav
    rx, ry, rz = rel[..., 0], rel[..., 1], rel[..., 2]
    return _range_bearing(rx, ry, rz, yaw), _range_bearing_jacobian(rx, ry, rz)


def _range_bearing_jacobian(rx: Array, ry: Array, rz: Array) -> Array:
    dxy2 = rx**2 + ry**2
    dxy = np.sqrt(dxy2)
    d2 = dxy2 + rz**2
    d = np.sqrt(d2)
    out = np.empty((*np.shape(rx), 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = rx / d, ry / d, rz / d
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = -ry / dxy2, rx / dxy2, 0.0
    e = -rz / (dxy * d2)
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = e * rx, e * ry, dxy / d2
    return out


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


# ---- inverses (a track's start): the same model read backwards ---------------------------


def camera_ray(uv: Array, uav: Array, yaw: Array, cam: CameraSettings) -> Array:
    """Unit direction, ENU, of the ray through pixel ``uv`` of cameras at ``uav`` with these
    yaws, shape ``(n, 3)``: every target on it projects to ``uv`` by
    :func:`camera_measurement` (the pinhole read backwards; ``uav`` only sets the shape)."""
    right, down, axis = _camera_axes(yaw)
    a = (uv[..., 0:1] - cam.width_px / 2) / cam.fx
    b = (uv[..., 1:2] - cam.height_px / 2) / cam.fy
    d = axis + a * right + b * down
    out: Array = d / np.linalg.norm(d, axis=-1, keepdims=True) + 0.0 * uav
    return out


def lidar_position(z: Array, uav: Array, yaw: Array) -> Array:
    """The target position, ENU, that :func:`lidar_measurement` maps to ``z = (range, az,
    el)`` from a LiDAR at ``uav`` with these yaws, shape ``(n, 3)``."""
    d, az, el = z[..., 0], z[..., 1] + yaw, z[..., 2]
    rel = np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az), d * np.sin(el)], -1)
    out: Array = uav + rel
    return out
