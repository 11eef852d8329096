"""Vehicle physics shared by the offline simulator and the mock MAVLink vehicle.

Pure functions on arrays, vectorised over vehicles: positions, velocities and commands are
``(N, 3)`` arrays in one Cartesian frame (the caller's: ENU in the simulator, NED in the mock
vehicle; nothing here depends on which axis is up). Time is an argument; there is no clock.

Two models, so that the simulator can fly the same way the mock vehicle does:

- :func:`double_integrator_step`, the paper's model: the acceleration ``u`` is the input
  (``m = 1 kg``, so force and acceleration coincide).
- :func:`lagged_velocity_step`, a multicopter under a velocity controller: the velocity
  follows the setpoint as a first-order lag of time constant ``tau``, with the acceleration
  bounded by ``a_max`` and the speed by ``v_max``.

Integrator: semi-implicit (symplectic) Euler, ``v' = v + a dt`` then ``p' = p + v' dt``,
stated here once for both models. The lag uses its exact discrete gain
``1 - exp(-dt / tau)``, so it stays stable for any ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Limits:
    """Speed and acceleration bounds (``math.inf`` for none)."""

    v_max: float = math.inf  # m/s, horizontal and vertical together (Euclidean norm)
    a_max: float = math.inf  # m/s^2

    def __post_init__(self) -> None:
        if not (self.v_max > 0 and self.a_max > 0):
            raise ValueError(f"limits must be positive, got {self}")


def clip_norm(x: Array, limit: float) -> Array:
    """Scale each row of ``x`` down to at most ``limit`` in Euclidean norm."""
    if math.isinf(limit):
        return x
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    scale = np.minimum(1.0, limit / np.maximum(norm, 1e-300))
    return np.asarray(x * scale, dtype=np.float64)


def double_integrator_step(
    p: Array, v: Array, u: Array, dt: float, limits: Limits = Limits()
) -> tuple[Array, Array, Array]:
    """One step of ``p'' = u``; returns ``(p, v, a)`` with ``a`` the acceleration applied.

    ``u`` is clipped to ``a_max``; the new velocity to ``v_max`` (the acceleration reported
    is then the one that produced the clipped velocity).
    """
    a = clip_norm(u, limits.a_max)
    v_new = clip_norm(v + a * dt, limits.v_max)
    a = (v_new - v) / dt
    return p + v_new * dt, v_new, a


def lagged_velocity_step(
    p: Array, v: Array, v_cmd: Array, dt: float, tau: float, limits: Limits = Limits()
) -> tuple[Array, Array, Array]:
    """One step of a velocity-controlled multicopter; returns ``(p, v, a)``.

    The setpoint is clipped to ``v_max``; the velocity moves toward it by the exact
    first-order-lag gain, with the change bounded by ``a_max * dt``.
    """
    if tau <= 0:
        raise ValueError(f"tau must be > 0, got {tau}")
    target = clip_norm(v_cmd, limits.v_max)
    gain = -math.expm1(-dt / tau)
    dv = clip_norm((target - v) * gain, limits.a_max * dt)
    v_new = v + dv
    return p + v_new * dt, v_new, dv / dt


def yaw_step(yaw: Array, yaw_cmd: Array, dt: float, max_rate: float) -> Array:
    """Turn each yaw toward its command along the short way, at most ``max_rate`` rad/s."""
    err = (yaw_cmd - yaw + math.pi) % (2 * math.pi) - math.pi
    step = np.clip(err, -max_rate * dt, max_rate * dt)
    return np.asarray((yaw + step + math.pi) % (2 * math.pi) - math.pi, dtype=np.float64)
