"""The one place where the companion converts between MAVLink's frames and the mission's.

Inside the project every position, velocity and yaw is in the mission's shared ENU frame
(x east, y north, z up, metres, radians; spec "Frames and units"). MAVLink speaks two other
frames, and this module is the only code that knows them:

- **Geodetic** (GLOBAL_POSITION_INT: latitude, longitude in degrees, altitude in metres).
  Each autopilot keeps its own local origin, so positions are built from geodetic
  coordinates about the *mission* origin, with pymap3d (WGS-84). The origin's altitude and
  the vehicle's must be on the same datum (both AMSL as the autopilots report them); the
  datum's offset then cancels, and the geoid's slope over a mission area is negligible.
- **LOCAL_NED** vectors (velocities, setpoints): north = y, east = x, down = -z. A velocity
  needs no origin, so setpoints go out in LOCAL_NED whatever the autopilot's origin is.
- **Yaw**: ENU yaw is counter-clockwise from east, NED yaw clockwise from north, so
  ``yaw_ned = pi/2 - yaw_enu`` (and back the same way), wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import pymap3d

Vec3 = tuple[float, float, float]
"""Plain floats: this runs on every control tick, where small numpy arrays cost more than
the arithmetic. Any sequence of three numbers (a numpy array too) is accepted."""

WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
"""pymap3d's default ellipsoid, made once (pymap3d makes it anew on every call otherwise)."""


@dataclass(frozen=True)
class GeodeticOrigin:
    """The mission origin: the ENU frame's (0, 0, 0)."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL, the same datum as the vehicles' GLOBAL_POSITION_INT.alt
    ecef: Vec3 = field(init=False, repr=False, compare=False)
    """The origin in ECEF metres (computed once: every position is taken relative to it)."""
    rotation: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    """sin and cos of the origin's latitude and longitude (ECEF -> ENU), computed once."""

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin out of range: {self}")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"origin altitude must be finite: {self}")
        x, y, z = pymap3d.geodetic2ecef(self.lat_deg, self.lon_deg, self.alt_m, WGS84)
        object.__setattr__(self, "ecef", (float(x), float(y), float(z)))
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        object.__setattr__(self, "rotation", (math.sin(lat0), math.cos(lat0),
                                              math.sin(lon0), math.cos(lon0)))


_A = WGS84.semimajor_axis
_B = WGS84.semiminor_axis
_A2 = _A**2
_B2_OVER_A2 = (_B / _A) ** 2


def geodetic_to_enu(lat_deg: float, lon_deg: float, alt_m: float, origin: GeodeticOrigin) -> Vec3:
    """A geodetic point as ENU metres about ``origin``.

    pymap3d's ``geodetic2ecef`` then ``uvw2enu`` about the origin's ECEF point, written out
    in ``math`` on plain floats (pymap3d runs every step through numpy's scalar functions,
    which costs several times the arithmetic on each control tick), with the origin's
    point and rotation computed once: the same formulas, so the same point to well under
    a micrometre (tests/companion/test_frames.py compares it with pymap3d)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    cos_lat, sin_lat = math.cos(lat), math.sin(lat)
    n = _A2 / math.hypot(_A * cos_lat, _B * sin_lat)  # prime vertical radius of curvature
    x = (n + alt_m) * cos_lat * math.cos(lon)
    y = (n + alt_m) * cos_lat * math.sin(lon)
    z = (n * _B2_OVER_A2 + alt_m) * sin_lat
    x0, y0, z0 = origin.ecef
    u, v, w = x - x0, y - y0, z - z0
    sin_lat0, cos_lat0, sin_lon0, cos_lon0 = origin.rotation
    t = cos_lon0 * u + sin_lon0 * v
    east = -sin_lon0 * u + cos_lon0 * v
    up = cos_lat0 * t + sin_lat0 * w
    north = -sin_lat0 * t + cos_lat0 * w
    return east, north, up


def enu_to_geodetic(p_enu: Sequence[float], origin: GeodeticOrigin) -> Vec3:
    """The inverse of :func:`geodetic_to_enu`: ``(lat_deg, lon_deg, alt_m)``."""
    lat, lon, alt = pymap3d.enu2geodetic(
        float(p_enu[0]), float(p_enu[1]), float(p_enu[2]),
        origin.lat_deg, origin.lon_deg, origin.alt_m,
    )
    return float(lat), float(lon), float(alt)


def enu_to_ned(v: Sequence[float]) -> Vec3:
    """An ENU vector in NED: ``(north, east, down) = (y, x, -z)``."""
    return float(v[1]), float(v[0]), -float(v[2])


def ned_to_enu(v: Sequence[float]) -> Vec3:
    """A NED vector in ENU: ``(east, north, up) = (e, n, -d)``."""
    return float(v[1]), float(v[0]), -float(v[2])


def wrap_pi(angle: float) -> float:
    """``angle`` wrapped to ``[-pi, pi)``."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_enu_to_ned(yaw_enu: float) -> float:
    """ENU yaw (CCW from east) as NED yaw (CW from north), wrapped."""
    return wrap_pi(math.pi / 2.0 - yaw_enu)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """NED yaw (CW from north) as ENU yaw (CCW from east), wrapped."""
    return wrap_pi(math.pi / 2.0 - yaw_ned)
