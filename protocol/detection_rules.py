"""What a detection must be to be believed: the plausibility rule of ``<p>/uav/<id>/detection``.

The envelope, sender, stamp and replay rules of :mod:`protocol.receive` apply to detections
as to every message (the sender must be the key's UAV, and so must the body's ``uav_id``);
the type makes every float finite and every covariance symmetric positive-definite. This
module adds what only a detection can be judged on, as a :data:`protocol.receive.BodyCheck`
(:func:`detection_check`) that plugs into :class:`~protocol.receive.ReceiveRules`:

``implausible``  a pixel outside the image; a LiDAR range beyond the sensor's maximum (plus
                 the noise's slack), or an angle outside its field of view (plus slack); a
                 sensor position beyond the mission frame's +-100 km;
``future``       an exposure time more than ``max_future_s`` ahead of the receiver's clock,
                 or after the message's own send time by more than that (a detection is
                 sent after it is exposed);
``stale``        an exposure time more than ``max_exposure_age_s`` before the receiver's clock.

The limits come from the sensors' settings (:meth:`DetectionLimits.from_sensors`, with the
planner's :class:`~gcs.planning.settings.CameraSettings` and ``LidarSettings``); the same
:func:`measurement_problem` judges what a detector on the UAV hands its companion
(:mod:`companion.sensing`), so a measurement the ground would refuse is never published.
The module is pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from typing import Protocol

from pydantic import BaseModel, ConfigDict, Field

from infoswarm.domain.detection import CameraMeasurement, Detection, LidarMeasurement
from protocol.messages import Header
from protocol.receive import BodyCheck, DropCause, Verdict

SLACK_SIGMAS = 5.0
"""A measured range or angle may pass the sensor's limit by this many noise sigmas: the
true value is gated by the limit, its noisy measurement is not (5 sigma: 6e-7 of the good
measurements at the edge are refused)."""

FRAME_LIMIT_M = 1e5
"""The mission frame spans +-100 km (:data:`protocol.messages.Metres`)."""


class CameraLimits(Protocol):
    """What the check needs of a camera's settings (``gcs.planning.settings.CameraSettings``)."""

    @property
    def width_px(self) -> int: ...
    @property
    def height_px(self) -> int: ...


class LidarLimits(Protocol):
    """What the check needs of a LiDAR's settings (``gcs.planning.settings.LidarSettings``)."""

    @property
    def hfov_deg(self) -> float: ...
    @property
    def vfov_deg(self) -> float: ...
    @property
    def range_max_m(self) -> float: ...
    @property
    def noise_range_m2(self) -> float: ...
    @property
    def noise_azimuth_deg2(self) -> float: ...
    @property
    def noise_elevation_deg2(self) -> float: ...


class DetectionLimits(BaseModel):
    """The limits a detection is judged against (build with :meth:`from_sensors`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    image_width_px: int = Field(default=1280, gt=0, description="camera image width, px (spec)")
    image_height_px: int = Field(default=720, gt=0, description="camera image height, px (spec)")
    lidar_range_max_m: float = Field(
        default=15.0 + SLACK_SIGMAS * math.sqrt(0.1), gt=0.0,
        description="largest believable LiDAR range, m: d_max plus 5 sigma of Q_lidar",
    )
    lidar_azimuth_max_rad: float = Field(
        default=math.radians(25.0 + SLACK_SIGMAS * math.sqrt(0.02)), gt=0.0, le=math.pi,
        description="largest believable |azimuth|, rad: HFOV/2 plus 5 sigma",
    )
    lidar_elevation_max_rad: float = Field(
        default=math.radians(20.0 + SLACK_SIGMAS * math.sqrt(0.015)), gt=0.0, le=math.pi / 2,
        description="largest believable |elevation|, rad: VFOV/2 plus 5 sigma",
    )
    max_exposure_age_s: float = Field(
        default=1.0, gt=0.0, le=60.0,
        description="older exposures are stale, s (as a state's max_age_s: a detection "
        "that old is of no use to a tracker at 30 Hz)",
    )
    max_future_s: float = Field(
        default=0.5, ge=0.0, le=60.0,
        description="tolerated clock skew of an exposure time ahead of the receiver's clock "
        "and of the message's send time, s (as the receive rules' max_future_s)",
    )

    @classmethod
    def from_sensors(
        cls, camera: CameraLimits, lidar: LidarLimits, *, max_exposure_age_s: float = 1.0,
        max_future_s: float = 0.5,
    ) -> DetectionLimits:
        """The limits of these sensors, each angle and range with :data:`SLACK_SIGMAS` of its
        noise as slack."""
        return cls(
            image_width_px=camera.width_px,
            image_height_px=camera.height_px,
            lidar_range_max_m=lidar.range_max_m + SLACK_SIGMAS * math.sqrt(lidar.noise_range_m2),
            lidar_azimuth_max_rad=min(math.pi, math.radians(
                lidar.hfov_deg / 2 + SLACK_SIGMAS * math.sqrt(lidar.noise_azimuth_deg2))),
            lidar_elevation_max_rad=min(math.pi / 2, math.radians(
                lidar.vfov_deg / 2 + SLACK_SIGMAS * math.sqrt(lidar.noise_elevation_deg2))),
            max_exposure_age_s=max_exposure_age_s,
            max_future_s=max_future_s,
        )


def measurement_problem(m: CameraMeasurement | LidarMeasurement, limits: DetectionLimits) -> str:
    """Why this measurement cannot be a real one of these sensors ('' if it can)."""
    if isinstance(m, CameraMeasurement):
        if not (0.0 <= m.u_px <= limits.image_width_px and 0.0 <= m.v_px <= limits.image_height_px):
            return (f"pixel ({m.u_px:.1f}, {m.v_px:.1f}) outside the "
                    f"{limits.image_width_px}x{limits.image_height_px} image")
        return ""
    if m.range_m > limits.lidar_range_max_m:
        return f"range {m.range_m:.2f} m beyond {limits.lidar_range_max_m:.2f} m"
    if abs(m.azimuth_rad) > limits.lidar_azimuth_max_rad:
        return f"azimuth {math.degrees(m.azimuth_rad):.2f} deg outside the field of view"
    if abs(m.elevation_rad) > limits.lidar_elevation_max_rad:
        return f"elevation {math.degrees(m.elevation_rad):.2f} deg outside the field of view"
    return ""


def judge_detection(
    d: Detection, header: Header, now: float, limits: DetectionLimits
) -> Verdict | None:
    """The detection rule (see the module's table): ``None`` to accept, else the verdict."""
    problem = measurement_problem(d.measurement, limits)
    if problem:
        return DropCause.IMPLAUSIBLE, problem
    if any(abs(x) > FRAME_LIMIT_M for x in d.pose.position):
        return DropCause.IMPLAUSIBLE, "sensor position beyond the mission frame's 100 km"
    t = d.exposure_unix
    if t - now > limits.max_future_s:
        return DropCause.FUTURE, f"exposure {t - now:.3f} s ahead"
    if t - header.stamp > limits.max_future_s:
        return DropCause.FUTURE, f"exposure {t - header.stamp:.3f} s after the message was sent"
    if now - t > limits.max_exposure_age_s:
        return DropCause.STALE, f"exposure {now - t:.3f} s old"
    return None


def detection_check(limits: DetectionLimits | None = None) -> BodyCheck[Detection]:
    """:func:`judge_detection` with these limits, for ``ReceiveRules(..., check=...)``."""
    fixed = limits or DetectionLimits()

    def check(d: Detection, header: Header, now: float) -> Verdict | None:
        return judge_detection(d, header, now, fixed)

    return check
