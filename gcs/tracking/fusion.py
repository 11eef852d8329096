"""The ground's fusion of detections into one target track (pure: time is an argument).

:class:`DetectionTracker` takes each :class:`~infoswarm.domain.detection.Detection` with the
time it was received, and offers the target estimate at any time (the
:class:`gcs.tracker.TargetTracker` protocol). What real detections do, and what it does:

- **Late and out of order.** A detection is held for ``reorder_window_s`` after the clock
  (the receive times and :meth:`DetectionTracker.advance`) and only then *committed*; held
  ones are applied in stamp order (equal stamps by UAV id), so that the same detections
  give the same estimate whatever the order they arrived in within the window. The
  estimate is not delayed by the window: it applies every detection received so far on
  top of the committed state. Each held detection keeps a snapshot of the state after it;
  one arriving out of order invalidates the snapshots stamped after it, and they are
  re-applied lazily, once, when an estimate or a commit needs them (a burst of reordered
  arrivals between two estimates costs one pass, not one per arrival). A detection stamped
  before the last committed one (i.e. later than the window) is **dropped and counted**
  (``late``): applying it properly would need the filter re-run from a stored history
  beyond the window, and one that late says the link is in trouble, which the counter
  shows; its information is at most one detection's among 30 per second per UAV.
- **Outliers and clutter.** The innovation's squared Mahalanobis distance is gated at the
  chi-square quantile ``gate_probability`` for the measurement's dimension (2 for a
  camera, 3 for a LiDAR); a detection outside is not fused and is counted (``gated``).
- **Start.** With no track, a LiDAR detection starts one at its fix (covariance ``J^-1
  R_eff J^-T`` from the Jacobian at the fix); camera detections wait (``held``) for a
  bearing from another UAV within ``start_pair_window_s`` whose ray makes at least
  ``min_triangulation_angle_deg`` with theirs: the two rays are triangulated (closest
  points, then Gauss-Newton on both pixels) and the covariance is the inverse of the pair's
  information, inflated by the velocity's uncertainty over the gap between their stamps.
  The velocity starts at zero with ``initial_velocity_sigma`` per axis.
- **Loss.** After ``lost_after_s`` without an accepted detection the track is lost: the
  estimate is no longer offered (``None``; the companions' target-lost failsafe acts), it
  is counted (``lost``), and the next detections start a new track.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

from gcs.planning.sensors import camera_ray, lidar_position
from gcs.planning.settings import CameraSettings
from gcs.tracking import ekf
from gcs.tracking.settings import FusionSettings
from infoswarm.domain.detection import Detection, LidarMeasurement
from infoswarm.domain.estimate import TrackEstimate

Array = npt.NDArray[np.float64]


class Outcome(Enum):
    """What one detection did to the filter."""

    ACCEPTED = "accepted"  # fused
    GATED = "gated"  # outside the chi-square gate
    UNUSABLE = "unusable"  # degenerate geometry (behind the camera, LiDAR straight above)
    STARTED = "started"  # started a track
    HELD = "held"  # a camera bearing waiting for a second one to start a track


@dataclass(frozen=True)
class FusionCounters:
    """Counts since construction, for the service to log and show."""

    accepted: int = 0
    gated: int = 0
    late: int = 0  # stamped before the last committed detection: dropped
    reordered: int = 0  # arrived after a later-stamped one, within the window: applied in order
    started: int = 0
    lost: int = 0
    unusable: int = 0
    held: int = 0


@dataclass(frozen=True)
class FilterState:
    """The filter after some detections; ``x is None``: no track."""

    x: Array | None = None
    p: Array | None = None
    stamp: float = -math.inf  # time of x, P
    last_accepted: float = -math.inf  # exposure of the last detection that started or updated
    held: tuple[Detection, ...] = ()  # camera bearings waiting to start a track


NO_TRACK = FilterState()


class Fuser:
    """The filter's step: one detection applied to one :class:`FilterState` (pure)."""

    def __init__(self, settings: FusionSettings, camera: CameraSettings) -> None:
        self.settings = settings
        self.camera = camera
        self.gate = {m: float(chi2.ppf(settings.gate_probability, m)) for m in (2, 3)}
        self._cos_min = math.cos(math.radians(settings.min_triangulation_angle_deg))

    def apply(self, state: FilterState, det: Detection) -> tuple[FilterState, Outcome]:
        t = det.exposure_unix
        if state.x is not None and t - state.last_accepted > self.settings.lost_after_s:
            state = NO_TRACK  # silent too long: this detection belongs to a new track
        if state.x is None or state.p is None:
            return self._start(state, det)
        x, p = ekf.predict(state.x, state.p, t - state.stamp, self.settings.accel_psd)
        obs = ekf.linearise(det, x[:3], self.camera)
        if obs is None:
            return state, Outcome.UNUSABLE
        pht, sinv, d2 = ekf.innovation(p, obs)
        if not d2 <= self.gate[obs.residual.shape[0]]:
            return state, Outcome.GATED
        xn, pn = ekf.update(x, p, obs, pht, sinv)
        return FilterState(xn, pn, max(t, state.stamp), t), Outcome.ACCEPTED

    # ---- start -------------------------------------------------------------------------

    def _start(self, state: FilterState, det: Detection) -> tuple[FilterState, Outcome]:
        if isinstance(det.measurement, LidarMeasurement):
            return self._start_lidar(det)
        t = det.exposure_unix
        window = self.settings.start_pair_window_s
        held = tuple(h for h in state.held
                     if abs(h.exposure_unix - t) <= window and h.uav_id != det.uav_id)
        best: tuple[float, Detection] | None = None
        ray = self._ray(det)
        for h in held:
            c = float(ray @ self._ray(h))
            if c <= self._cos_min and (best is None or c < best[0]):
                best = (c, h)
        if best is not None:
            started = self._triangulate(det, best[1])
            if started is not None:
                return started, Outcome.STARTED
        return replace(state, held=(*held, det)), Outcome.HELD

    def _start_lidar(self, det: Detection) -> tuple[FilterState, Outcome]:
        pose = det.pose
        uav = np.array([pose.position])
        pos = lidar_position(det.measurement.vector()[None], uav, np.array([pose.yaw_rad]))[0]
        obs = ekf.linearise(det, pos, self.camera)
        if obs is None:
            return NO_TRACK, Outcome.UNUSABLE
        jinv = np.linalg.inv(obs.jacobian)
        return self._new_track(pos, jinv @ obs.noise @ jinv.T, det.exposure_unix), Outcome.STARTED

    def _ray(self, det: Detection) -> Array:
        pose = det.pose
        ray: Array = camera_ray(det.measurement.vector()[None], np.array([pose.position]),
                                np.array([pose.yaw_rad]), self.camera)[0]
        return ray

    def _triangulate(self, a: Detection, b: Detection) -> FilterState | None:
        """Start from two camera bearings: closest points of the rays, Gauss-Newton on both
        pixels, covariance from the pair's information at the solution."""
        oa, ob = a.pose.position_array(), b.pose.position_array()
        ua, ub = self._ray(a), self._ray(b)
        c = float(ua @ ub)
        w = oa - ob
        d, e = float(ua @ w), float(ub @ w)
        den = 1.0 - c * c
        sa, sb = (c * e - d) / den, (e - c * d) / den
        if sa <= 0.0 or sb <= 0.0:
            return None  # the rays meet behind a camera
        pos = 0.5 * (oa + sa * ua + ob + sb * ub)
        info = np.zeros((3, 3))
        for _ in range(5):
            info, grad = np.zeros((3, 3)), np.zeros(3)
            for det in (a, b):
                obs = ekf.linearise(det, pos, self.camera)
                if obs is None:
                    return None
                rinv = np.linalg.inv(obs.noise)
                info += obs.jacobian.T @ rinv @ obs.jacobian
                grad += obs.jacobian.T @ rinv @ obs.residual
            step = np.linalg.solve(info, grad)
            pos = pos + step
            if float(np.linalg.norm(step)) < 1e-6:
                break
        gap = abs(a.exposure_unix - b.exposure_unix)
        cov = np.linalg.inv(info) + (self.settings.initial_velocity_sigma * gap) ** 2 * np.eye(3)
        return self._new_track(pos, cov, max(a.exposure_unix, b.exposure_unix))

    def _new_track(self, pos: Array, cov_pos: Array, t: float) -> FilterState:
        p = np.zeros((6, 6))
        p[:3, :3] = 0.5 * (cov_pos + cov_pos.T)
        p[3:, 3:] = self.settings.initial_velocity_sigma**2 * np.eye(3)
        return FilterState(np.concatenate([pos, np.zeros(3)]), p, t, t)


@dataclass
class _Pending:
    key: tuple[float, int, int]  # (exposure, UAV, arrival): a canonical order for equal stamps
    det: Detection
    after: FilterState
    outcome: Outcome


class DetectionTracker:
    """Fuses detections into the target estimate (implements ``TargetTracker``).

    Feed each detection with :meth:`add` (with its receive time), call :meth:`advance` with
    the clock on every loop (it commits held detections and declares a silent track lost
    even when nothing arrives), read :meth:`estimate` and :attr:`counters`. Not
    thread-safe: the service serialises calls (one lock), as it does for the other
    trackers."""

    def __init__(self, settings: FusionSettings | None = None,
                 camera: CameraSettings | None = None) -> None:
        self.settings = settings or FusionSettings()
        self._fuser = Fuser(self.settings, camera or CameraSettings())
        self._base = NO_TRACK  # after the committed detections
        self._committed_stamp = -math.inf  # exposure of the last committed detection
        self._pending: list[_Pending] = []  # held, in stamp order
        self._valid = 0  # the first _valid held ones have current snapshots
        self._clock = -math.inf
        self._seq = 0
        self._latest_exposure = -math.inf
        self._live = False
        self._counts: dict[str, int] = dict.fromkeys(FusionCounters.__dataclass_fields__, 0)

    # ---- input -------------------------------------------------------------------------

    def add(self, det: Detection, received_unix: float) -> bool:
        """Take one detection received at ``received_unix``; False if it was dropped as late
        (stamped before the last committed one)."""
        t = det.exposure_unix
        if t < self._committed_stamp:
            self._counts["late"] += 1
            self.advance(received_unix)
            return False
        if t < self._latest_exposure:
            self._counts["reordered"] += 1
        self._latest_exposure = max(self._latest_exposure, t)
        key = (t, det.uav_id, self._seq)
        self._seq += 1
        i = bisect.bisect_right(self._pending, key, key=lambda e: e.key)
        self._pending.insert(i, _Pending(key, det, NO_TRACK, Outcome.HELD))
        self._valid = min(self._valid, i)  # the snapshots from i on are re-applied lazily
        self.advance(received_unix)
        return True

    def advance(self, now: float) -> None:
        """Move the clock to ``now`` (never back): commit the detections held longer than
        the window, and declare the track lost after the silence."""
        self._clock = max(self._clock, now)
        horizon = self._clock - self.settings.reorder_window_s
        n = 0
        while n < len(self._pending) and self._pending[n].key[0] <= horizon:
            n += 1
        if n:
            self._settle(n)
            for e in self._pending[:n]:
                self._commit(e)
            del self._pending[:n]
            self._valid -= n
        # a fresh committed track stays fresh through the held detections (they are later
        # than its last accepted one, and a reset needs the silence): apply them only if not
        live = self._offered(self._base) is not None or self._offered(self._head()) is not None
        if self._live and not live:
            self._counts["lost"] += 1
        self._live = live

    # ---- output ------------------------------------------------------------------------

    def estimate(self, t: float) -> TrackEstimate | None:
        """The target predicted at ``t`` from every detection so far; ``None`` with no
        track or a lost one."""
        s = self._offered(self._head())
        if s is None or s.x is None or s.p is None:
            return None
        x, p = ekf.predict(s.x, s.p, t - s.stamp, self.settings.accel_psd)
        return TrackEstimate(stamp=t, position=x[:3].copy(), velocity=x[3:].copy(),
                             covariance=p.copy())

    @property
    def counters(self) -> FusionCounters:
        return FusionCounters(**self._counts)

    @property
    def live(self) -> bool:
        """A track is offered (at the clock)."""
        return self._offered(self._head()) is not None

    # ---- internals ---------------------------------------------------------------------

    def _head(self) -> FilterState:
        """The state after every detection received (applying the held ones not yet)."""
        self._settle(len(self._pending))
        return self._pending[-1].after if self._pending else self._base

    def _offered(self, s: FilterState) -> FilterState | None:
        if s.x is None or self._clock - s.last_accepted > self.settings.lost_after_s:
            return None
        return s

    def _settle(self, upto: int) -> None:
        """Make the snapshots of the first ``upto`` held detections current: apply, in stamp
        order, those after the earliest one inserted since they were last applied."""
        if self._valid >= upto:
            return
        i = self._valid
        state = self._pending[i - 1].after if i > 0 else self._base
        for e in self._pending[i:upto]:
            state, e.outcome = self._fuser.apply(state, e.det)
            e.after = state
        self._valid = upto

    def _commit(self, e: _Pending) -> None:
        self._base = e.after
        self._committed_stamp = e.key[0]
        self._counts[e.outcome.value] += 1
