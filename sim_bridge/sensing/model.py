"""The simulated sensor: what one UAV's camera or LiDAR measures of the target (pure).

From the target's true position and the vehicle's TRUE pose (the mock's truth, not the
autopilot's estimate: the GPS error the companion's pose carries is then a real error of
the detection, as on an aircraft), with the one sensor model of the project
(:mod:`gcs.planning.sensors`, spec "The perception loop"):

- **field of view**: the camera sees the target when it is in front of it and its true
  pixel is inside the image (equivalently ``|atan(x/z)| <= HFOV/2`` and
  ``|atan(y/z)| <= VFOV/2`` about the yaw, pitch 0) and within ``range_max_m``; the LiDAR
  when ``|azimuth| <= HFOV/2``, ``|elevation| <= VFOV/2`` and the range ``<= range_max_m``.
  Each limit is inclusive (the planner's coverage counts an edge as covered);
- **detection**: a target in view is detected with probability ``detection_probability``;
- **noise**: the measurement is the true one plus zero-mean Gaussian noise of covariance
  Q_cam (px^2) or Q_lidar (m^2, rad^2); a LiDAR azimuth is wrapped to [-pi, pi). A camera
  pixel that the noise puts outside the image is not reported (a detector cannot), and
  counted (``lost_at_edge``): a bias of the edge, a few pixels wide, that a real camera
  has too;
- **clutter**: ``clutter_rate_per_s`` false detections a second on average (Poisson per
  exposure), uniform in the image (camera) or in the field-of-view volume (LiDAR: range
  density ~ r^2, azimuth uniform, sin(elevation) uniform), whether the target is in view
  or not, with the same covariance as a true detection.

Every random draw comes from the :class:`numpy.random.Generator` the sensor is given, so a
run is reproducible from its seed. No clock, no I/O: the driver
(:mod:`sim_bridge.sensing.driver`) says when an exposure is and where everything is.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from gcs.planning.sensors import camera_measurement, camera_noise, lidar_measurement, lidar_noise
from gcs.planning.settings import CameraSettings, LidarSettings
from infoswarm.domain.detection import CameraMeasurement, LidarMeasurement
from infoswarm.domain.plan import Sensor

Array = npt.NDArray[np.float64]
Measurement = CameraMeasurement | LidarMeasurement


class SimulatedSensorSettings(BaseModel):
    """The simulated sensors' behaviour (issue 9; the models and noise are the planner's)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    camera_rate_hz: float = Field(
        default=30.0, gt=0.0, le=1000.0, description="camera exposures per second (issue 9)"
    )
    lidar_rate_hz: float = Field(
        default=10.0, gt=0.0, le=1000.0, description="LiDAR scans per second (issue 9)"
    )
    detection_probability: float = Field(
        default=0.95, ge=0.0, le=1.0,
        description="chance a target in view is detected in one exposure (issue 9)",
    )
    clutter_rate_per_s: float = Field(
        default=0.0, ge=0.0, le=1000.0,
        description="false detections per second per sensor, on average (issue 9: default 0)",
    )
    seed: int = Field(default=0, ge=0, description="seed of every draw (vehicle i: a child)")

    def rate_hz(self, sensor: Sensor) -> float:
        return self.camera_rate_hz if sensor is Sensor.CAMERA else self.lidar_rate_hz


def true_measurement(
    sensor: Sensor, target: Array, position: Array, yaw: float,
    camera: CameraSettings, lidar: LidarSettings,
) -> Array | None:
    """The noiseless measurement of the target if it is in the sensor's view, else None
    (one target and one pose, ``(3,)`` each: the planner's functions take them unbatched)."""
    t = np.asarray(target, dtype=np.float64).reshape(3)
    p = np.asarray(position, dtype=np.float64).reshape(3)
    if sensor is Sensor.CAMERA:
        dx, dy, dz = (float(x) for x in t - p)
        if dx * dx + dy * dy + dz * dz > camera.range_max_m**2:
            return None
        if dx * math.cos(yaw) + dy * math.sin(yaw) <= 0.0:
            return None  # behind the image plane (or in it)
        uv: Array = camera_measurement(t, p, yaw, camera)  # type: ignore[arg-type]
        if not (0.0 <= uv[0] <= camera.width_px and 0.0 <= uv[1] <= camera.height_px):
            return None
        return uv
    rae: Array = lidar_measurement(t, p, yaw)  # type: ignore[arg-type]
    if (rae[0] > lidar.range_max_m or not rae[0] > 0.0
            or abs(rae[1]) > math.radians(lidar.hfov_deg) / 2
            or abs(rae[2]) > math.radians(lidar.vfov_deg) / 2):
        return None
    return rae


@dataclass
class SimulatedSensor:
    """One UAV's sensor: :meth:`expose` is one exposure (a camera frame, a LiDAR scan)."""

    sensor: Sensor
    settings: SimulatedSensorSettings
    camera: CameraSettings
    lidar: LidarSettings
    rng: np.random.Generator

    def __post_init__(self) -> None:
        q = camera_noise(self.camera) if self.sensor is Sensor.CAMERA else lidar_noise(self.lidar)
        self.noise: Array = q
        self._sigma: Array = np.sqrt(np.diag(q))
        cov = tuple(tuple(float(x) for x in row) for row in q)
        # validated once (the covariance is the sensor's own, the same in every report);
        # each report is a copy with its values, which _measurement has checked
        self._template: Measurement = (
            CameraMeasurement(u_px=0.0, v_px=0.0, covariance=cov)
            if self.sensor is Sensor.CAMERA else
            LidarMeasurement(range_m=1.0, azimuth_rad=0.0, elevation_rad=0.0,
                             covariance=cov))
        self.counts: Counter[str] = Counter()
        self._clutter_per_exposure = (
            self.settings.clutter_rate_per_s / self.settings.rate_hz(self.sensor)
        )

    def expose(self, target: Array | None, position: Array, yaw: float) -> list[Measurement]:
        """What one exposure reports: the target (if in view and detected) and the clutter.

        ``target`` None: no target exists (only clutter can be reported)."""
        self.counts["exposures"] += 1
        out: list[Measurement] = []
        truth = None if target is None else true_measurement(
            self.sensor, target, position, yaw, self.camera, self.lidar)
        if truth is not None:
            self.counts["in_view"] += 1
            if self.rng.random() < self.settings.detection_probability:
                noisy = truth + self._sigma * self.rng.standard_normal(truth.shape[0])
                m = self._measurement(noisy)
                if m is None:
                    self.counts["lost_at_edge"] += 1
                else:
                    self.counts["detections"] += 1
                    out.append(m)
            else:
                self.counts["missed"] += 1
        # numpy's Poisson of mean 0 returns 0 without a draw: skipping it keeps the stream
        clutter_n = int(self.rng.poisson(self._clutter_per_exposure)) \
            if self._clutter_per_exposure > 0.0 else 0
        for _ in range(clutter_n):
            clutter = self._measurement(self._clutter())
            if clutter is not None:
                self.counts["clutter"] += 1
                out.append(clutter)
        return out

    def _clutter(self) -> Array:
        rng = self.rng
        if self.sensor is Sensor.CAMERA:
            return np.array([rng.uniform(0.0, self.camera.width_px),
                             rng.uniform(0.0, self.camera.height_px)])
        h = math.radians(self.lidar.hfov_deg) / 2
        v = math.radians(self.lidar.vfov_deg) / 2
        r = self.lidar.range_max_m * rng.random() ** (1.0 / 3.0)
        el = math.asin(rng.uniform(-math.sin(v), math.sin(v)))
        return np.array([max(r, 1e-6), rng.uniform(-h, h), el])

    def _measurement(self, z: Array) -> Measurement | None:
        """The report of ``z``, or None for one a detector cannot make. Every value is
        checked here, finite included (a NaN fails each comparison), so the report is a
        copy of the validated template: pydantic's validation of the covariance was half
        the simulated sensors' cost at 48 UAVs (the companion validates every datagram it
        receives, as from any detector)."""
        if self.sensor is Sensor.CAMERA:
            u, v = float(z[0]), float(z[1])
            if not (0.0 <= u <= self.camera.width_px and 0.0 <= v <= self.camera.height_px):
                return None
            return self._template.model_copy(update={"u_px": u, "v_px": v})
        r, az, el = float(z[0]), float(z[1]), float(z[2])
        if not (0.0 < r < math.inf and math.isfinite(az) and math.isfinite(el)):
            return None
        az = (az + math.pi) % (2 * math.pi) - math.pi
        el = min(max(el, -math.pi / 2), math.pi / 2)
        return self._template.model_copy(
            update={"range_m": r, "azimuth_rad": az, "elevation_rad": el})


@dataclass
class ExposureClock:
    """When a sensor at ``rate_hz`` exposes, on a loop that ticks at its own times.

    :meth:`due` says whether the tick at ``t`` exposes: the first tick at or after each
    ``start + k / rate_hz``. The exposure then happens at the tick's time, where the
    vehicle's true pose is exactly known, and the long-run rate is exactly ``rate_hz``
    while the loop ticks faster (intervals jitter by one tick: 20 or 40 ms for 30 Hz on a
    50 Hz loop). A loop that stalls does not make up the frames it missed (a camera does
    not either): they are skipped and counted in ``skipped``."""

    rate_hz: float
    start: float
    skipped: int = 0
    _k: int = 0

    def due(self, t: float) -> bool:
        if self.start + self._k / self.rate_hz > t:
            return False
        passed = math.floor((t - self.start) * self.rate_hz) + 1  # due times <= t
        self.skipped += max(0, passed - self._k - 1)
        self._k = max(self._k + 1, passed)
        return True
