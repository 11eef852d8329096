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
from collections.abc import Sequence
from dataclasses import dataclass

from companion.settings import GeofenceSettings, LimitSettings

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class GuardedSetpoint:
    velocity_enu: Vec3  # m/s
    yaw_enu: float  # rad
    clamped: bool  # the guard changed the velocity


def limit_velocity(v: Vec3, limits: LimitSettings) -> Vec3:
    """Climb/descent rate and speed limits; the direction is kept."""
    x, y, z = v
    scale = 1.0
    if z > limits.max_climb_m_s:
        scale = limits.max_climb_m_s / z
    elif z < -limits.max_descent_m_s:
        scale = -limits.max_descent_m_s / z
    speed = math.sqrt(x * x + y * y + z * z) * scale
    if speed > limits.max_speed_m_s:
        scale *= limits.max_speed_m_s / speed
    return (x * scale, y * scale, z * scale) if scale != 1.0 else v


def fence_velocity(v: Vec3, p: Sequence[float], fence: GeofenceSettings) -> Vec3:
    """Remove the part of ``v`` that would carry ``p`` over a fence boundary."""
    if not fence.enabled:
        return v
    x, y, z = v
    t = fence.lookahead_s
    if z > 0:
        z = min(z, max(0.0, fence.ceiling_m - p[2]) / t)
    else:
        z = max(z, -max(0.0, p[2] - fence.floor_m) / t)
    r = math.hypot(p[0], p[1])
    if r > 1e-9:
        ux, uy = p[0] / r, p[1] / r
        outward = x * ux + y * uy
        allowed = max(0.0, fence.radius_m - r) / t
        if outward > allowed:
            x -= (outward - allowed) * ux
            y -= (outward - allowed) * uy
    return (x, y, z)


def guard_setpoint(
    velocity_enu: Sequence[float],
    yaw_enu: float,
    position_enu: Sequence[float],
    limits: LimitSettings,
    fence: GeofenceSettings,
) -> GuardedSetpoint | None:
    """The setpoint that may be sent, or None when nothing may (a non-finite input)."""
    v = (float(velocity_enu[0]), float(velocity_enu[1]), float(velocity_enu[2]))
    p = (float(position_enu[0]), float(position_enu[1]), float(position_enu[2]))
    if not all(math.isfinite(c) for c in (*v, *p, yaw_enu)):
        return None
    out = fence_velocity(limit_velocity(v, limits), p, fence)
    return GuardedSetpoint(velocity_enu=out, yaw_enu=float(yaw_enu), clamped=out != v)
