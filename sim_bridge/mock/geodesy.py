"""Local NED to geodetic, batched over the fleet, and the default home points.

pymap3d does the WGS84 work (the companions use it for the way back, so the two agree to
floating point). Altitudes are heights above the WGS84 ellipsoid; the mock has no geoid, so
its "AMSL" is the ellipsoidal height, consistently in and out.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pymap3d

from sim_bridge.mock.settings import Home, MockSettings

Array = npt.NDArray[np.float64]


def ned_to_geodetic(ned: Array, homes: Array) -> Array:
    """``(N, 3)`` NED positions about ``(N, 3)`` homes (lat, lon, alt) -> ``(N, 3)`` geodetic."""
    lat, lon, alt = pymap3d.ned2geodetic(
        ned[:, 0], ned[:, 1], ned[:, 2], homes[:, 0], homes[:, 1], homes[:, 2]
    )
    return np.column_stack([lat, lon, alt]).astype(np.float64)


def default_homes(settings: MockSettings, count: int) -> list[Home]:
    """Vehicle i's home: ``home_spacing_m * i`` east of the base home (with
    ``home_per_row``: column ``i % per_row`` east, row ``i // per_row`` south), ground raised
    by ``home_alt_step_m * i``: different points, so clients must use a shared frame."""
    base = settings.home
    k = np.arange(count, dtype=np.float64)
    per_row = settings.home_per_row or max(count, 1)
    east = settings.home_spacing_m * (k % per_row)
    north = -settings.home_spacing_m * (k // per_row)
    lat, lon, _ = pymap3d.ned2geodetic(
        north, east, np.zeros(count), base.lat, base.lon, base.alt
    )
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    return [
        Home(lat=float(lat[i]), lon=float(lon[i]), alt=base.alt + settings.home_alt_step_m * i)
        for i in range(count)
    ]
