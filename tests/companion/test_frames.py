"""The MAVLink-boundary frames: against pymap3d, hand cases and their inverses."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.frames import (
    GeodeticOrigin,
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    ned_to_enu,
    wrap_pi,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)

ORIGIN = GeodeticOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)  # PX4 SITL home
# WGS-84 radii at the origin (meridional M and prime-vertical N), for hand cases.
_A, _E2 = 6378137.0, 6.69437999014e-3
_S = math.sin(math.radians(ORIGIN.lat_deg))
M_RADIUS = _A * (1 - _E2) / (1 - _E2 * _S**2) ** 1.5
N_RADIUS = _A / math.sqrt(1 - _E2 * _S**2)


def test_origin_maps_to_zero() -> None:
    p = geodetic_to_enu(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m, ORIGIN)
    np.testing.assert_allclose(p, 0.0, atol=1e-9)


def test_hand_cases_north_east_up() -> None:
    # 1e-5 deg of latitude is M * 1e-5 * pi/180 metres north (about 1.11 m); tolerance 1 mm.
    dlat = 1e-5
    p = geodetic_to_enu(ORIGIN.lat_deg + dlat, ORIGIN.lon_deg, ORIGIN.alt_m, ORIGIN)
    np.testing.assert_allclose(p, [0.0, M_RADIUS * math.radians(dlat), 0.0], atol=1e-3)
    dlon = 1e-5
    p = geodetic_to_enu(ORIGIN.lat_deg, ORIGIN.lon_deg + dlon, ORIGIN.alt_m, ORIGIN)
    east = N_RADIUS * math.cos(math.radians(ORIGIN.lat_deg)) * math.radians(dlon)
    np.testing.assert_allclose(p, [east, 0.0, 0.0], atol=1e-3)
    p = geodetic_to_enu(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m + 12.5, ORIGIN)
    np.testing.assert_allclose(p, [0.0, 0.0, 12.5], atol=1e-6)


@given(
    e=st.floats(-2000, 2000), n=st.floats(-2000, 2000), u=st.floats(-100, 500)
)
def test_enu_geodetic_round_trip_and_pymap3d(e: float, n: float, u: float) -> None:
    lat, lon, alt = enu_to_geodetic(np.array([e, n, u]), ORIGIN)
    ref = pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    assert (lat, lon, alt) == pytest.approx(ref, abs=1e-12)
    back = geodetic_to_enu(lat, lon, alt, ORIGIN)
    np.testing.assert_allclose(back, [e, n, u], atol=1e-6)  # micrometres over 2 km


def test_enu_ned_vectors_by_hand() -> None:
    np.testing.assert_array_equal(enu_to_ned(np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu(np.array([2.0, 1.0, -3.0])), [1.0, 2.0, 3.0])
    # east in ENU is east in NED (second component); climbing is negative down
    np.testing.assert_array_equal(enu_to_ned(np.array([0.0, 0.0, 1.0])), [0.0, 0.0, -1.0])


@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3))
def test_enu_ned_inverse(v: list[float]) -> None:
    x = np.array(v)
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(x)), x)
    assert np.linalg.norm(enu_to_ned(x)) == pytest.approx(np.linalg.norm(x))


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [
        (0.0, math.pi / 2),  # facing east
        (math.pi / 2, 0.0),  # facing north
        (math.pi, -math.pi / 2),  # facing west
        (-math.pi / 2, -math.pi),  # facing south: pi, wrapped to -pi
    ],
)
def test_yaw_hand_cases(yaw_enu: float, yaw_ned: float) -> None:
    assert yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned)
    assert wrap_pi(yaw_ned_to_enu(yaw_ned) - yaw_enu) == pytest.approx(0.0, abs=1e-12)


@given(st.floats(-20.0, 20.0))
def test_yaw_round_trip_and_range(yaw: float) -> None:
    ned = yaw_enu_to_ned(yaw)
    assert -math.pi <= ned < math.pi
    assert wrap_pi(yaw_ned_to_enu(ned) - yaw) == pytest.approx(0.0, abs=1e-9)
    # the heading's unit vector agrees: ENU (cos, sin) is NED (north=sin, east=cos)
    assert math.cos(ned) == pytest.approx(math.sin(yaw), abs=1e-9)
    assert math.sin(ned) == pytest.approx(math.cos(yaw), abs=1e-9)


def test_origin_refuses_out_of_range() -> None:
    with pytest.raises(ValueError, match="origin"):
        GeodeticOrigin(lat_deg=91.0, lon_deg=0.0, alt_m=0.0)


@given(
    dlat=st.floats(-0.2, 0.2), dlon=st.floats(-0.2, 0.2), alt=st.floats(-100.0, 3000.0),
    lat0=st.floats(-80.0, 80.0), lon0=st.floats(-179.0, 179.0),
)
def test_geodetic_to_enu_is_pymap3ds_geodetic2enu(
    dlat: float, dlon: float, alt: float, lat0: float, lon0: float
) -> None:
    origin = GeodeticOrigin(lat_deg=lat0, lon_deg=lon0, alt_m=100.0)
    lat, lon = lat0 + dlat, lon0 + dlon
    ref = pymap3d.geodetic2enu(lat, lon, alt, lat0, lon0, 100.0)
    got = geodetic_to_enu(lat, lon, alt, origin)
    assert all(type(c) is float for c in got)
    np.testing.assert_allclose(got, [float(c) for c in ref], rtol=0.0, atol=1e-6)  # 1 um
