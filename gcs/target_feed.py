"""Where the ground service's target estimate comes from (thread-safe; clock passed in).

Three sources, one interface (``estimate(t)``), chosen by ``[gcs.target] source``:

- ``detections`` (the default): the swarm's own sensors. Every UAV's detections on
  ``<p>/uav/<id>/detection`` are fused by :class:`gcs.tracking.DetectionTracker` (the EKF on
  the planner's sensor model). Until the first track starts, the estimate is the operator's
  *cue* (``[gcs.target.cue]``: where the target was designated, with its uncertainty), so
  that the swarm can be planned and flown to where its sensors will see the target. Once a
  track has started the cue is never used again: a track lost after the silence gives no
  estimate, and the companions' target-lost failsafe acts.
- ``external``: another tracker's estimates on ``<p>/track``, extrapolated.
- ``debug_truth``: a Kalman filter of the simulator's truth with white noise added. A
  debugging aid only (it ignores the formation entirely): never what a mission flies on.
"""

from __future__ import annotations

import math
import threading
from enum import StrEnum

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from gcs.tracker import ConstantVelocityKF, ExternalTrack, TrackerSettings
from gcs.tracking import DetectionTracker, FusionCounters, FusionSettings
from infoswarm.domain.detection import Detection
from infoswarm.domain.estimate import TrackEstimate
from infoswarm.domain.plan import Vec3
from protocol.messages import TargetEstimate


class TargetSource(StrEnum):
    DETECTIONS = "detections"  # the swarm's own detections, fused (EKF)
    EXTERNAL = "external"  # another tracker's estimates on <p>/track (sender "tracker")
    DEBUG_TRUTH = "debug_truth"  # the simulator's truth plus noise: a debugging aid only


class TrackStatus(StrEnum):
    NONE = "none"  # nothing known of the target
    CUED = "cued"  # only the operator's cue: the swarm's sensors have not started a track
    TRACKING = "tracking"
    LOST = "lost"  # a track started and fell silent: no estimate is offered


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TargetCue(_Settings):
    """Where the target was designated before the swarm's sensors see it."""

    position_enu_m: Vec3 = Field(description="designated target position, mission ENU, m")
    sigma_m: float = Field(
        default=5.0, gt=0.0, le=1000.0, description="1-sigma per axis of the designation, "
        "m (spec: the planner's default prior is isotropic 5 m)",
    )
    velocity_sigma_mps: float = Field(
        default=1.0, gt=0.0, le=100.0, description="1-sigma per axis of its velocity, m/s"
    )


class TargetSettings(_Settings):
    source: TargetSource = TargetSource.DETECTIONS
    cue: TargetCue | None = Field(
        default=None, description="the operator's designation, the estimate until a track "
        "starts (source 'detections'); without one, planning waits for a track",
    )
    observation_sigma_m: float = Field(
        default=0.1, gt=0.0, le=100.0,
        description="debug_truth only: noise added to the truth, 1-sigma per axis",
    )
    observation_hz: float = Field(
        default=10.0, gt=0.0, le=100.0, description="debug_truth only: observations per second"
    )
    publish_hz: float = Field(
        default=20.0, gt=0.0, le=100.0, description="target estimates sent to the companions"
    )
    seed: int = Field(default=0, ge=0, description="seed of the debug_truth noise")


def estimate_message(est: TrackEstimate) -> TargetEstimate:
    var = np.clip(np.diag(est.covariance), 0.0, None)
    return TargetEstimate(
        position=tuple(float(x) for x in est.position),
        velocity=tuple(float(x) for x in est.velocity),
        position_sigma=tuple(min(1e4, math.sqrt(v)) for v in var[:3]),
        velocity_sigma=tuple(min(100.0, math.sqrt(v)) for v in var[3:]),
        stamp=est.stamp,
    )


class TargetFeed:
    """The target estimate from the configured source; Zenoh's threads feed it."""

    def __init__(self, target: TargetSettings, tracker: TrackerSettings,
                 fusion: FusionSettings, fusion_tracker: DetectionTracker) -> None:
        self._s = target
        self._kf = ConstantVelocityKF(tracker)
        self._ext = ExternalTrack(tracker.accel_psd)
        self._fusion = fusion_tracker
        self._fusion_settings = fusion
        self._rng = np.random.default_rng(target.seed)
        self._lock = threading.Lock()
        self._last_obs = -math.inf
        self._started = False  # a track from the swarm's detections has existed

    @property
    def source(self) -> TargetSource:
        return self._s.source

    def on_detection(self, det: Detection, received_at: float) -> bool:
        """One UAV's detection; False if the fusion dropped it as late."""
        return self.on_detections([(det, received_at)])[0]

    def on_detections(self, batch: list[tuple[Detection, float]]) -> list[bool]:
        """Detections taken in together, each with its receive time, in arrival order
        (the ground's detections intake); per detection, False if the fusion dropped it as
        late (or the estimate is not the fusion's)."""
        if self._s.source is not TargetSource.DETECTIONS:
            return [False] * len(batch)
        with self._lock:
            return [self._fusion.add(det, at) for det, at in batch]

    def on_track(self, est: TargetEstimate) -> None:
        """An external tracker's estimate on ``<p>/track`` (Zenoh's thread)."""
        if self._s.source is not TargetSource.EXTERNAL:
            return
        var = np.maximum(np.concatenate([est.position_sigma, est.velocity_sigma]), 1e-3) ** 2
        with self._lock:
            self._ext.set(TrackEstimate(est.stamp, np.asarray(est.position),
                                        np.asarray(est.velocity), np.diag(var)))

    def on_truth(self, truth: TargetEstimate) -> None:
        """The simulated target's truth on ``<p>/sim/truth`` (debug_truth only)."""
        if self._s.source is not TargetSource.DEBUG_TRUTH:
            return
        pos = np.asarray(truth.position)
        with self._lock:
            if truth.stamp - self._last_obs < 1.0 / self._s.observation_hz - 1e-6:
                return
            self._last_obs = truth.stamp
            z = pos + self._rng.normal(scale=self._s.observation_sigma_m, size=3)
            self._kf.update(truth.stamp, z, self._s.observation_sigma_m)

    def advance(self, now: float) -> None:
        """Move the fusion's clock (commits held detections, declares a silent track lost)."""
        if self._s.source is TargetSource.DETECTIONS:
            with self._lock:
                self._fusion.advance(now)
                self._started = self._started or self._fusion.live

    def estimate(self, t: float) -> TrackEstimate | None:
        with self._lock:
            if self._s.source is TargetSource.EXTERNAL:
                return self._ext.estimate(t)
            if self._s.source is TargetSource.DEBUG_TRUTH:
                return self._kf.estimate(t)
            est = self._fusion.estimate(t)
            if est is not None:
                self._started = True
                return est
            if self._started or self._s.cue is None:
                return None
            return self._cued(t, self._s.cue)

    def status(self, t: float) -> TrackStatus:
        if self._s.source is not TargetSource.DETECTIONS:
            return TrackStatus.NONE if self.estimate(t) is None else TrackStatus.TRACKING
        with self._lock:
            if self._fusion.live:
                return TrackStatus.TRACKING
            if self._started:
                return TrackStatus.LOST
            return TrackStatus.NONE if self._s.cue is None else TrackStatus.CUED

    def counters(self) -> FusionCounters:
        with self._lock:
            return self._fusion.counters

    @staticmethod
    def _cued(t: float, cue: TargetCue) -> TrackEstimate:
        var = [cue.sigma_m**2] * 3 + [cue.velocity_sigma_mps**2] * 3
        return TrackEstimate(stamp=t, position=np.asarray(cue.position_enu_m, dtype=np.float64),
                             velocity=np.zeros(3), covariance=np.diag(var))
