"""The extended Kalman filter's steps on the constant-velocity state (pure functions).

State ``x = [p, v]`` (ENU, m and m/s), covariance ``P`` (6x6). A detection is linearised
about the predicted target by the planner's own measurement functions and Jacobians
(:mod:`gcs.planning.sensors`: one model, planner, tracker and simulator); the sensor's own
position error enters as ``R_eff = R + J_pose Sigma_pose J_pose^T`` with ``J_pose = -J``
(the measurement depends on ``p_t - p_i`` only) and ``Sigma_pose = sigma^2 I``, i.e.
``R_eff = R + sigma^2 J J^T``.

The update uses the structure ``H = [J, 0]``: ``P H^T = P[:, :3] J^T`` and ``S = J P_pp J^T
+ R_eff``, and the covariance step ``P - K (P H^T)^T`` (equal to the Joseph form for the
optimal gain; symmetrised). Numpy's per-call overhead dominates on 6x6: every step is
written in as few array operations as it takes (``benchmarks/fusion.py`` times them).
:func:`update_reference` is the textbook path (full ``H``, Joseph form) that the tests hold
it against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import camera_model, lidar_model, wrap_angle
from gcs.planning.settings import CameraSettings
from infoswarm.domain.detection import Detection, LidarMeasurement

Array = npt.NDArray[np.float64]

_I6 = np.eye(6)
_U = np.eye(6, k=3)  # position += dt * velocity
_B_PP = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
_B_VV = np.diag([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
_B_PV = np.eye(6, k=3) + np.eye(6, k=-3)

MIN_DEPTH_M = 0.1
"""A camera detection whose predicted target is nearer the image plane than this (or
behind it) cannot be linearised: the pinhole's 1/Z blows up."""


@dataclass(frozen=True)
class Linearised:
    """A detection linearised about a target position."""

    residual: Array  # (m,) z - h(p), the azimuth wrapped
    jacobian: Array  # (m, 3) dh/dp_target
    noise: Array  # (m, m) R_eff


def linearise(det: Detection, target: Array, cam: CameraSettings) -> Linearised | None:
    """Residual, Jacobian and effective noise of ``det`` about ``target`` (3,); ``None`` if
    the geometry is degenerate there (camera: target not in front; LiDAR: straight above
    or below, where the azimuth is undefined). One detection, unbatched: the sensor model
    on ``(3,)`` positions (:mod:`gcs.planning.sensors`)."""
    pose = det.pose
    uav = np.array(pose.position)
    rel = target - uav
    m = det.measurement
    if isinstance(m, LidarMeasurement):
        if rel[0] * rel[0] + rel[1] * rel[1] < 1e-12:
            return None
        h, j = lidar_model(target, uav, pose.yaw_rad)
        nu = m.vector() - h
        nu[1] = wrap_angle(nu[1])
    else:
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        if c * rel[0] + s * rel[1] < MIN_DEPTH_M:
            return None
        h, j = camera_model(target, uav, pose.yaw_rad, cam)
        nu = m.vector() - h
    r = m.noise()
    s2 = pose.position_sigma_m**2
    if s2 > 0.0:
        r = r + s2 * (j @ j.T)
    return Linearised(nu, j, r)


def predict(x: Array, p: Array, dt: float, q: float) -> tuple[Array, Array]:
    """Constant-velocity prediction by ``dt`` >= 0: ``F x`` and ``F P F^T + Q(dt)`` with the
    exact white-acceleration noise of :func:`gcs.tracker.cv_process_noise`, assembled from
    constant blocks (``F = I + dt U``; ``Q = q (dt^3/3 B_pp + dt^2/2 B_pv + dt B_vv)``)."""
    if dt <= 0.0:
        return x, p
    f = _I6 + dt * _U
    return f @ x, f @ p @ f.T + (q * dt**3 / 3.0) * _B_PP + (q * dt * dt / 2.0) * _B_PV + (
        q * dt) * _B_VV


def innovation(p: Array, obs: Linearised) -> tuple[Array, Array, float]:
    """``P H^T`` (6, m), ``S^-1`` (m, m) and the squared Mahalanobis distance of the
    residual ``nu^T S^-1 nu``."""
    pht = p[:, :3] @ obs.jacobian.T
    sinv = _inverse(obs.jacobian @ pht[:3] + obs.noise)
    return pht, sinv, float(obs.residual @ sinv @ obs.residual)


def _inverse(s: Array) -> Array:
    """``S^-1`` of an innovation covariance (symmetric positive definite): a camera's 2x2
    in closed form (half the time of ``np.linalg.inv``), a LiDAR's 3x3 by numpy."""
    if s.shape == (2, 2):
        (a, b), (c, d) = s.tolist()
        det = a * d - b * c
        return np.array([[d / det, -b / det], [-c / det, a / det]])
    out: Array = np.linalg.inv(s).astype(np.float64, copy=False)
    return out


def update(x: Array, p: Array, obs: Linearised, pht: Array, sinv: Array) -> tuple[Array, Array]:
    """The Kalman update with an innovation from :func:`innovation`: ``K = P H^T S^-1``,
    ``x + K nu``, ``P - K (P H^T)^T`` (symmetrised)."""
    k = pht @ sinv
    pn = p - k @ pht.T
    return x + k @ obs.residual, 0.5 * (pn + pn.T)


def update_reference(x: Array, p: Array, obs: Linearised) -> tuple[Array, Array]:
    """Textbook EKF update: full ``H = [J, 0]``, explicit inverse, Joseph form."""
    m = obs.residual.shape[0]
    h = np.hstack([obs.jacobian, np.zeros((m, 3))])
    s = h @ p @ h.T + obs.noise
    k = p @ h.T @ np.linalg.inv(s)
    a = np.eye(6) - k @ h
    return x + k @ obs.residual, a @ p @ a.T + k @ obs.noise @ k.T
