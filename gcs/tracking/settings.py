"""Settings of the detection fusion (spec "The perception loop"; every default from it or
stated where chosen here)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from gcs.tracker import TrackerSettings


class FusionSettings(BaseModel):
    """The extended Kalman filter of detections: motion model, reorder, gate, start, loss."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    accel_psd: float = Field(
        default=TrackerSettings.model_fields["accel_psd"].default, gt=0.0, le=100.0,
        description="white-acceleration spectral density q, m^2/s^3 (spec: as the position "
        "tracker's)",
    )
    reorder_window_s: float = Field(
        default=0.2, ge=0.0, le=5.0,
        description="a detection is committed this long after it was received, so that "
        "later-arriving earlier-stamped ones are applied in stamp order (spec); one older "
        "than the last committed one is dropped and counted as late",
    )
    gate_probability: float = Field(
        default=0.997, gt=0.5, lt=1.0,
        description="chi-square gate: the probability a true detection passes, for the "
        "measurement's dimension (spec 99.7%)",
    )
    lost_after_s: float = Field(
        default=2.0, gt=0.0, le=60.0,
        description="the track is lost after this long without an accepted detection; the "
        "estimate is then no longer offered (spec)",
    )
    initial_velocity_sigma: float = Field(
        default=2.0, gt=0.0, le=100.0,
        description="1-sigma per axis of a new track's velocity, m/s (as the position "
        "tracker's; a start from one fix observes no velocity)",
    )
    start_pair_window_s: float = Field(
        default=0.2, gt=0.0, le=5.0,
        description="two camera bearings start a track only if taken this close in time "
        "(chosen: the target moves < 0.2 m in it; the start covariance is inflated by "
        "initial_velocity_sigma times the gap)",
    )
    min_triangulation_angle_deg: float = Field(
        default=10.0, gt=0.0, lt=90.0,
        description="two camera rays closer in angle than this do not start a track "
        "(chosen: below ~10 deg the depth error grows as 1/sin of the angle)",
    )
