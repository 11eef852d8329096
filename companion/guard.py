"""The last check on a velocity setpoint before it goes to the autopilot (pure).

Whatever produced it, a setpoint leaves the companion only through :func:`guard_setpoint`:

1. every number finite (NaN or infinity: refused, nothing is sent);
2. the climb and descent rates within their limits, then the speed within its limit
   (the direction is kept: the vector is scaled, never bent);
3. the geofence, a cylinder about the mission origin: the speed toward a boundary is at
   most the distance left to it divided by ``lookahead_s``, so the vehicle slows as it nears
   the fence and never crosses it; outside the fence only motion back inside is allowed.

The lifecycle's part (only a streaming phase sends) is the daemon's ``SetpointGate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.settings import GeofenceSettings, LimitSettings

Vector = npt.NDArray[np.float64]


@dataclass(frozen=True)
class GuardedSetpoint:
    velocity_enu: Vector  # m/s, shape (3,)
    yaw_enu: float  # rad
    clamped: bool  # the guard changed the velocity


def _all_finite(*values: Vector | float) -> bool:
    return all(bool(np.all(np.isfinite(v))) for v in values)


def limit_velocity(v: Vector, limits: LimitSettings) -> Vector:
    """Climb/descent rate and speed limits; the direction is kept."""
    out = np.array(v, dtype=np.float64)
    if out[2] > limits.max_climb_m_s:
        out *= limits.max_climb_m_s / out[2]
    elif out[2] < -limits.max_descent_m_s:
        out *= -limits.max_descent_m_s / out[2]
    speed = float(np.linalg.norm(out))
    if speed > limits.max_speed_m_s:
        out *= limits.max_speed_m_s / speed
    return out


def fence_velocity(v: Vector, p: Vector, fence: GeofenceSettings) -> Vector:
    """Remove the part of ``v`` that would carry ``p`` over a fence boundary."""
    if not fence.enabled:
        return v
    out = np.array(v, dtype=np.float64)
    t = fence.lookahead_s
    up_room = max(0.0, fence.ceiling_m - float(p[2]))
    down_room = max(0.0, float(p[2]) - fence.floor_m)
    out[2] = min(out[2], up_room / t) if out[2] > 0 else max(out[2], -down_room / t)
    r = math.hypot(float(p[0]), float(p[1]))
    if r > 1e-9:
        radial = np.array([p[0] / r, p[1] / r, 0.0])
        outward = float(out @ radial)
        allowed = max(0.0, fence.radius_m - r) / t
        if outward > allowed:
            out -= (outward - allowed) * radial
    return out


def guard_setpoint(
    velocity_enu: Vector,
    yaw_enu: float,
    position_enu: Vector,
    limits: LimitSettings,
    fence: GeofenceSettings,
) -> GuardedSetpoint | None:
    """The setpoint that may be sent, or None when nothing may (a non-finite input)."""
    if not _all_finite(velocity_enu, yaw_enu, position_enu):
        return None
    v = fence_velocity(limit_velocity(velocity_enu, limits), position_enu, fence)
    clamped = not np.array_equal(v, velocity_enu)
    return GuardedSetpoint(velocity_enu=v, yaw_enu=float(yaw_enu), clamped=clamped)
