"""Which telemetry is due when: one schedule per vehicle, changed by SET_MESSAGE_INTERVAL.

Time is an argument. A stream of interval ``T`` started at ``t0`` is due at ``t0 + k T``;
when the caller falls behind, the stream skips ahead instead of bursting to catch up.
"""

from __future__ import annotations

import math

from sim_bridge.mock.enums import MavResult, MsgId
from sim_bridge.mock.messages import BUILDERS
from sim_bridge.mock.settings import TelemetrySettings

_EPS = 1e-9

DEFAULT_STREAMS: dict[str, MsgId] = {
    "heartbeat": MsgId.HEARTBEAT,
    "sys_status": MsgId.SYS_STATUS,
    "extended_sys_state": MsgId.EXTENDED_SYS_STATE,
    "attitude": MsgId.ATTITUDE,
    "local_position_ned": MsgId.LOCAL_POSITION_NED,
    "global_position_int": MsgId.GLOBAL_POSITION_INT,
    "gps_raw_int": MsgId.GPS_RAW_INT,
    "battery_status": MsgId.BATTERY_STATUS,
    "home_position": MsgId.HOME_POSITION,
}
MIN_INTERVAL_S = 1.0 / 1000.0  # fastest stream the mock accepts (1 kHz)


class Schedule:
    """Stream intervals (s; None = off) and their next due times."""

    def __init__(self, rates: TelemetrySettings, now: float = 0.0) -> None:
        self._defaults: dict[int, float | None] = {}
        for name, msgid in DEFAULT_STREAMS.items():
            hz = float(getattr(rates, name))
            self._defaults[msgid] = 1.0 / hz if hz > 0 else None
        self.intervals: dict[int, float | None] = dict(self._defaults)
        self._next: dict[int, float] = {m: now for m in self.intervals}

    def due(self, now: float) -> list[int]:
        """The message ids due at ``now``, in a fixed order; advances their due times."""
        out: list[int] = []
        for msgid, interval in self.intervals.items():
            if interval is None:
                continue
            nxt = self._next[msgid]
            if now + _EPS >= nxt:
                out.append(msgid)
                nxt += interval
                self._next[msgid] = nxt if nxt + _EPS > now else now + interval
        return out

    def set_interval(self, msgid: int, interval_us: float, now: float) -> MavResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, > 0 sets it.

        As PX4: HEARTBEAT cannot be changed and an unknown message is DENIED.
        """
        if msgid == MsgId.HEARTBEAT or msgid not in BUILDERS or not math.isfinite(interval_us):
            return MavResult.DENIED
        if interval_us < 0:
            self.intervals[msgid] = None
        elif interval_us == 0:
            self.intervals[msgid] = self._defaults.get(msgid)
        else:
            self.intervals[msgid] = max(interval_us * 1e-6, MIN_INTERVAL_S)
        self._next[msgid] = now
        return MavResult.ACCEPTED

    def interval_us(self, msgid: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 off, 0 not available, else the interval."""
        if msgid not in BUILDERS:
            return 0
        interval = self.intervals.get(msgid)
        return -1 if interval is None else round(interval * 1e6)
