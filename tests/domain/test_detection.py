"""The detection type refuses what no sensor measures: non-finite, non-PD, mismatched kinds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from infoswarm.domain.detection import Detection, LidarMeasurement
from infoswarm.domain.plan import Sensor


def camera(**over: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"kind": "camera", "u_px": 640.0, "v_px": 360.0,
                         "covariance": ((6.0, 0.0), (0.0, 6.0))}
    d.update(over)
    return d


def detection(measurement: dict[str, Any], sensor: Sensor = Sensor.CAMERA) -> Detection:
    return Detection(uav_id=3, sensor=sensor, exposure_unix=1.7e9, measurement=measurement,
                     pose={"position": (1.0, 2.0, 3.0), "yaw_rad": 0.5})


def test_round_trip_through_json() -> None:
    d = detection(camera())
    assert Detection.model_validate_json(d.model_dump_json()) == d


@pytest.mark.parametrize("cov", [((6.0, 0.0), (0.0, -1.0)), ((6.0, 7.0), (7.0, 6.0)),
                                 ((6.0, 1.0), (0.0, 6.0)), ((0.0, 0.0), (0.0, 0.0))])
def test_covariance_must_be_symmetric_positive_definite(cov: Any) -> None:
    with pytest.raises(ValidationError, match="covariance"):
        detection(camera(covariance=cov))


def test_non_finite_refused() -> None:
    with pytest.raises(ValidationError):
        detection(camera(u_px=math.nan))


def test_kind_must_match_sensor() -> None:
    with pytest.raises(ValidationError, match="lidar detection carries a camera"):
        detection(camera(), sensor=Sensor.LIDAR)


def test_lidar_angles_in_range() -> None:
    lidar = {"kind": "lidar", "range_m": 8.0, "azimuth_rad": 4.0, "elevation_rad": 0.1,
             "covariance": ((0.1, 0, 0), (0, 1e-5, 0), (0, 0, 1e-5))}
    with pytest.raises(ValidationError, match="azimuth"):
        detection(lidar, sensor=Sensor.LIDAR)
    lidar["azimuth_rad"] = 0.2
    assert detection(lidar, sensor=Sensor.LIDAR).measurement.vector()[1] == 0.2


@settings(max_examples=500, deadline=None, derandomize=True)
@given(st.integers(2, 3), st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9),
       st.floats(-1.0, 1.0))
def test_the_covariance_check_agrees_with_numpy(n: int, values: list[float], shift: float) -> None:
    """Symmetric matrices near the positive-definite boundary: accepted iff numpy's
    Cholesky succeeds (an independent implementation, LAPACK)."""
    a = np.array(values[: n * n]).reshape(n, n)
    c = (a @ a.T) / 3.0 + shift * np.eye(n)  # PSD plus a shift that may make it indefinite
    c = (c + c.T) / 2
    try:
        np.linalg.cholesky(c)
        expected = True
    except np.linalg.LinAlgError:
        expected = False
    rows = tuple(tuple(float(x) for x in row) for row in c)
    m = camera(covariance=rows) if n == 2 else None
    if n == 2:
        ok = _valid(lambda: detection(m))
    else:
        ok = _valid(lambda: LidarMeasurement(range_m=5.0, azimuth_rad=0.0, elevation_rad=0.0,
                                             covariance=rows))
    # at exactly zero pivots the two may round differently: skip that sliver
    if abs(np.linalg.eigvalsh(c).min()) > 1e-9:
        assert ok == expected, (c, ok, expected)


def _valid(build: Any) -> bool:
    try:
        build()
    except ValidationError:
        return False
    return True
