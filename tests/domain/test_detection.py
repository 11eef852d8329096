"""The detection type refuses what no sensor measures: non-finite, non-PD, mismatched kinds."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pydantic import ValidationError

from infoswarm.domain.detection import Detection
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
