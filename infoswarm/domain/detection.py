"""A detection: one measurement of the target by one UAV's sensor, with the pose it was taken from.

The sensor model is the planner's (``gcs.planning.sensors``, spec "The perception loop"):

- camera: the pixel ``(u, v)`` of the target, pinhole on the UAV's yaw with zero pitch,
  principal point at the image centre, image x right and y down; covariance in px^2;
- LiDAR: range, azimuth and elevation of the target in the sensor's frame (azimuth from the
  yaw axis, counter-clockwise, in [-pi, pi); elevation above the horizontal); covariance in
  m^2 and rad^2.

A detector on the aircraft produces the :data:`Measurement` and its exposure time; the
companion adds the :class:`SensorPose` it had at that time (interpolated from telemetry) and
publishes the :class:`Detection`. Every float is finite and every covariance symmetric
positive-definite, by type: a value that is not cannot be built.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Self

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, model_validator

from infoswarm.domain.plan import Sensor, Vec3

Array = npt.NDArray[np.float64]

Matrix2 = tuple[tuple[float, float], tuple[float, float]]
Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _check_covariance(rows: tuple[tuple[float, ...], ...], what: str) -> None:
    """Symmetric (to 1e-9 relative) and positive-definite (a Cholesky factorisation of
    the lower triangle exists, as numpy's). In plain Python: for a 2x2 or 3x3 matrix that
    is ~15x faster than numpy, and every detection on the wire passes here."""
    n = len(rows)
    scale = max(1.0, max(abs(x) for row in rows for x in row))
    for i in range(n):
        for j in range(i):
            a, b = rows[i][j], rows[j][i]
            if not abs(a - b) <= 1e-12 * scale + 1e-9 * abs(b):
                raise ValueError(f"{what} must be symmetric")
    lower: list[list[float]] = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = rows[i][j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            if i == j:
                if not acc > 0.0:
                    raise ValueError(f"{what} must be positive-definite")
                lower[i][i] = math.sqrt(acc)
            else:
                lower[i][j] = acc / lower[j][j]


class CameraMeasurement(_Frozen):
    """Pixel of the target's centre in the image."""

    kind: Literal["camera"] = "camera"
    u_px: float = Field(description="image x, pixels, right from the left edge")
    v_px: float = Field(description="image y, pixels, down from the top edge")
    covariance: Matrix2 = Field(description="noise covariance of (u, v), px^2")

    @model_validator(mode="after")
    def _pd(self) -> Self:
        _check_covariance(self.covariance, "camera covariance")
        return self

    def vector(self) -> Array:
        return np.array([self.u_px, self.v_px])

    def noise(self) -> Array:
        return np.array(self.covariance, dtype=np.float64)


class LidarMeasurement(_Frozen):
    """Range, azimuth and elevation of the target in the LiDAR's frame."""

    kind: Literal["lidar"] = "lidar"
    range_m: float = Field(gt=0.0, description="distance to the target, m")
    azimuth_rad: float = Field(
        ge=-math.pi, le=math.pi, description="from the yaw axis, counter-clockwise, rad"
    )
    elevation_rad: float = Field(
        ge=-math.pi / 2, le=math.pi / 2, description="above the horizontal, rad"
    )
    covariance: Matrix3 = Field(description="noise covariance of (range, az, el), m^2, rad^2")

    @model_validator(mode="after")
    def _pd(self) -> Self:
        _check_covariance(self.covariance, "lidar covariance")
        return self

    def vector(self) -> Array:
        return np.array([self.range_m, self.azimuth_rad, self.elevation_rad])

    def noise(self) -> Array:
        return np.array(self.covariance, dtype=np.float64)


Measurement = Annotated[CameraMeasurement | LidarMeasurement, Field(discriminator="kind")]
"""What a detector hands its companion: one measurement in the sensor's own terms."""


class SensorPose(_Frozen):
    """Where the sensor was and where it looked when the measurement was taken."""

    position: Vec3 = Field(description="sensor position in the mission's ENU frame, m")
    yaw_rad: float = Field(
        ge=-2 * math.pi, le=2 * math.pi, description="ENU yaw, from +x counter-clockwise, rad"
    )
    position_sigma_m: float = Field(
        default=0.0, ge=0.0, le=1e3,
        description="1-sigma of the sensor's own position per axis, m (0: exact); the "
        "autopilot's reported accuracy on an aircraft",
    )

    def position_array(self) -> Array:
        return np.array(self.position, dtype=np.float64)


class Detection(_Frozen):
    """One measurement of the target by one UAV's sensor."""

    uav_id: int = Field(ge=0, le=255, description="the UAV whose sensor measured")
    sensor: Sensor
    exposure_unix: float = Field(ge=0.0, le=1e11, description="exposure time, UNIX seconds")
    measurement: Measurement
    pose: SensorPose

    @model_validator(mode="after")
    def _kind_matches(self) -> Self:
        if self.measurement.kind != self.sensor.value:
            raise ValueError(
                f"a {self.sensor.value} detection carries a {self.measurement.kind} measurement"
            )
        return self
