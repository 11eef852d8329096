"""The UAV's own pose over the last seconds, from its telemetry, at any exposure time.

Each control tick adds the fixes that came since the last (ENU position, yaw, the wall time
each was taken);
:meth:`PoseHistory.at` interpolates linearly between the two fixes around a time (the yaw
along the shorter arc). It refuses, with the reason, a time

``pose_too_old``  before the oldest fix kept (``span_s`` of history),
``pose_not_yet``  after the newest fix (the caller waits for the next one, or gives up),
``pose_gap``      between two fixes more than ``max_gap_s`` apart (telemetry was lost:
                  a straight line through the gap is a guess, not a pose).

Pure: times are given, never read.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

Vec3 = tuple[float, float, float]


class PoseMiss(StrEnum):
    TOO_OLD = "pose_too_old"
    NOT_YET = "pose_not_yet"
    GAP = "pose_gap"


@dataclass(frozen=True, slots=True)
class Pose:
    t: float  # UNIX s
    position: Vec3  # m, ENU
    yaw: float  # rad, ENU


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PoseHistory:
    """Fixes of the last ``span_s`` seconds, in time order (one thread adds and reads)."""

    def __init__(self, span_s: float = 2.0, max_gap_s: float = 0.2) -> None:
        self.span_s = span_s
        self.max_gap_s = max_gap_s
        self._poses: deque[Pose] = deque()
        self._times: deque[float] = deque()

    def __len__(self) -> int:
        return len(self._poses)

    @property
    def newest(self) -> float | None:
        """The time of the newest fix kept (None before the first)."""
        return self._times[-1] if self._times else None

    def add(self, t: float, position: Vec3, yaw: float) -> None:
        """A fix taken at ``t``; one not newer than the newest is ignored (the same fix
        seen on two ticks)."""
        if self._times and t <= self._times[-1]:
            return
        self._poses.append(Pose(t, (position[0], position[1], position[2]), yaw))
        self._times.append(t)
        while self._times[0] < t - self.span_s:
            self._poses.popleft()
            self._times.popleft()

    def at(self, t: float) -> Pose | PoseMiss:
        times = self._times
        if not times or t > times[-1]:
            return PoseMiss.NOT_YET
        if t < times[0]:
            return PoseMiss.TOO_OLD
        i = bisect.bisect_left(times, t)  # times[i-1] < t <= times[i]
        b = self._poses[i]
        if times[i] == t:
            return b
        a = self._poses[i - 1]
        if b.t - a.t > self.max_gap_s:
            return PoseMiss.GAP
        w = (t - a.t) / (b.t - a.t)
        pa, pb = a.position, b.position
        return Pose(
            t,
            (pa[0] + w * (pb[0] - pa[0]), pa[1] + w * (pb[1] - pa[1]), pa[2] + w * (pb[2] - pa[2])),
            _wrap(a.yaw + w * _wrap(b.yaw - a.yaw)),
        )
