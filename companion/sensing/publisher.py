"""Each measurement with the UAV's pose at its exposure, published as a Detection.

:class:`DetectionPublisher` runs on the control loop's thread (:meth:`tick`, once per
tick, after the tick's own fix is known): it records the fix in the :class:`PoseHistory`,
drains the :class:`DetectionSource`, and for each measurement, in arrival order:

``wrong_sensor``  a measurement of the other sensor kind (a camera UAV publishes no LiDAR
                  detection): dropped;
``future``        an exposure more than ``max_ahead_s`` after the companion's clock: dropped;
``stale``         an exposure more than ``max_age_s`` before it: dropped;
``pose_*``        no pose at the exposure (:mod:`companion.sensing.pose`); a measurement
                  newer than the newest fix waits (``pose_wait_s`` at most) for the next;
``invalid``       a detection the domain type refuses (a pose out of its ranges);

otherwise it is published on ``<p>/uav/<id>/detection``. Waiting measurements are bounded
(``max_pending``; the oldest is dropped as ``overflow``). Counters, for the status:
``detections.published`` and ``detections.dropped.<cause>`` (the source's causes too).
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Callable

from pydantic import ValidationError

from companion.frames import GeodeticOrigin, geodetic_to_enu, yaw_ned_to_enu
from companion.inputs import OwnState
from companion.link.base import GeodeticFix, Telemetry
from companion.sensing.pose import Pose, PoseHistory, PoseMiss
from companion.sensing.source import DetectionSource, SensedMeasurement
from infoswarm.domain.detection import Detection, SensorPose
from infoswarm.domain.plan import Sensor

log = logging.getLogger(__name__)

Vec3 = tuple[float, float, float]


class DetectionPublisher:
    """The companion's side of the sensor seam (one thread: the control loop)."""

    def __init__(
        self,
        uav_id: int,
        sensor: Sensor,
        source: DetectionSource,
        publish: Callable[[Detection], None],
        *,
        position_sigma_m: float = 0.0,
        pose_history_s: float = 2.0,
        max_pose_gap_s: float = 0.2,
        pose_wait_s: float = 0.25,
        max_age_s: float = 0.2,
        max_ahead_s: float = 0.05,
        max_pending: int = 256,
        close: Callable[[], None] | None = None,
        clock_offset: Callable[[], float] = lambda: 0.0,
    ) -> None:
        """``clock_offset``: this computer's clock minus mission time (protocol.clocks): the
        detector stamps its exposures with this computer's clock, the wire is in mission
        time (``wall``)."""
        self.uav_id = uav_id
        self.sensor = sensor
        self.source = source
        self._publish = publish
        self._close = close
        self._clock_offset = clock_offset
        self.position_sigma_m = position_sigma_m
        self.history = PoseHistory(pose_history_s, max_pose_gap_s)
        self.pose_wait_s = pose_wait_s
        self.max_age_s = max_age_s
        self.max_ahead_s = max_ahead_s
        self._pending: deque[SensedMeasurement] = deque(maxlen=max_pending)
        self._counts: Counter[str] = Counter()

    def on_tick(self, wall: float, now: float, tel: Telemetry, own: OwnState | None,
                origin: GeodeticOrigin) -> None:
        """The daemon's hook: one control tick at wall time ``wall`` (monotonic ``now``).

        The pose of a fix is its position and the heading of the same GLOBAL_POSITION_INT
        (its ``hdg``, 0.01 deg): ATTITUDE comes at a lower rate (10 Hz, the control law
        needs no more), so its yaw can be 100 ms older than the position, which at 0.5
        rad/s is 70 px of a camera. Without a heading in the fix, ATTITUDE's yaw is used.
        The fix is stamped with the autopilot's own time of it (``taken_at``), not with
        when it arrived: a loaded companion reads it tens of ms late. Every fix since the
        last tick goes into the history (``tel.recent_fixes``, mapped about ``origin``),
        not only the newest: a loop that runs late would otherwise interpolate across the
        fixes it skipped (measured at 48 UAVs, loops half of the time late: the detections'
        heading error 2.22 mrad rms with the newest fix only, 0.48-0.72 with every fix,
        0.23-0.29 with the fixes also mapped from their arrival; benchmarks/residuals.py,
        docs/perception.md)."""
        if own is None or tel.fix is None:
            self.tick(wall, None)
            return
        newest = self.history.newest
        recent = tel.recent_fixes
        first = len(recent) - 1  # the fixes not recorded at an earlier tick: from the newest
        while first > 0 and (newest is None or wall - (now - recent[first - 1].taken_at) > newest):
            first -= 1  # back, usually one or two of the 16
        for fix in recent[first:-1]:
            self.history.add(wall - (now - fix.taken_at), geodetic_to_enu(
                fix.lat_deg, fix.lon_deg, fix.alt_m, origin), self._yaw(fix, own))
        self.tick(wall, (wall - (now - own.taken_at), own.position, self._yaw(tel.fix, own)))

    @staticmethod
    def _yaw(fix: GeodeticFix, own: OwnState) -> float:
        heading = fix.heading_ned
        return yaw_ned_to_enu(heading) if heading is not None else own.yaw

    def tick(self, wall: float, fix: tuple[float, Vec3, float] | None) -> None:
        """One control tick at wall time ``wall``; ``fix`` the newest own fix as (wall time
        it was taken, ENU position, ENU yaw), or None before the first."""
        if fix is not None:
            self.history.add(*fix)
        arrived = self.source.poll()
        if arrived:
            room = self._pending.maxlen or 0
            overflow = len(self._pending) + len(arrived) - room
            if overflow > 0:
                self._drop("overflow", overflow)
            self._pending.extend(arrived)
        kept: deque[SensedMeasurement] = deque(maxlen=self._pending.maxlen)
        while self._pending:
            m = self._pending.popleft()
            if not self._judge(m, wall):
                kept.append(m)  # waits for a newer fix
        self._pending = kept

    def _judge(self, m: SensedMeasurement, wall: float) -> bool:
        """Publish or drop ``m`` (True), or keep it waiting for its pose (False)."""
        if m.measurement.kind != self.sensor.value:
            return self._drop("wrong_sensor")
        t = m.exposure_unix - self._clock_offset()  # in mission time
        if t - wall > self.max_ahead_s:
            return self._drop("future")
        if wall - t > self.max_age_s:
            return self._drop("stale")
        pose = self.history.at(t)
        if pose is PoseMiss.NOT_YET:
            if wall - t <= self.pose_wait_s:
                return False
            return self._drop(pose.value)
        if isinstance(pose, PoseMiss):
            return self._drop(pose.value)
        return self._send(m, pose, t)

    def _send(self, m: SensedMeasurement, pose: Pose, t: float) -> bool:
        try:
            detection = Detection(
                uav_id=self.uav_id, sensor=self.sensor, exposure_unix=t,
                measurement=m.measurement,
                pose=SensorPose(position=pose.position, yaw_rad=pose.yaw,
                                position_sigma_m=self.position_sigma_m),
            )
        except ValidationError:
            return self._drop("invalid")
        self._publish(detection)
        self._counts["published"] += 1
        return True

    def _drop(self, cause: str, n: int = 1) -> bool:
        self._counts[f"dropped.{cause}"] += n
        if self._counts[f"dropped.{cause}"] == n:
            log.warning("detection dropped: %s; further ones are only counted", cause)
        return True

    @property
    def pending(self) -> int:
        return len(self._pending)

    def counters(self) -> dict[str, int]:
        """Non-zero counters, named for the status (``detections.<name>``)."""
        out = {f"detections.{k}": v for k, v in self._counts.items() if v}
        out.update({f"detections.dropped.{k}": v for k, v in self.source.dropped().items() if v})
        return out

    def close(self) -> None:
        self.source.close()
        if self._close is not None:
            self._close()
