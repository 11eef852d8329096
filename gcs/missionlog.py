"""The mission log: every plan, target estimate, state, status, command, acknowledgement
and phase change, one JSON object a line, with the time the ground service saw it.

::

    {"t": 1765571234.52, "kind": "state", "body": {"uav_id": 3, "position": [...], ...}}

Bodies are the protocol's message bodies (``protocol.messages``) dumped to JSON, or, for
``event`` and ``notice``, ``{"phase": ..., "reason": ...}``. ``infoswarm report LOG`` reads
the file back (:func:`read_log`) into the same summary the ground service printed.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import IO, Any

from pydantic import BaseModel


class LogKind(StrEnum):
    PLAN = "plan"
    TARGET = "target"
    TRUTH = "truth"  # the simulated target's true position (simulation only)
    STATE = "state"
    STATUS = "status"
    COMMAND = "command"
    ACK = "ack"
    EVENT = "event"  # a mission phase change
    NOTICE = "notice"  # something the operator should know (a UAV lost, a late ack)
    DETECTION = "detection"  # one UAV's measurement of the target, as the ground received it
    TRACK = "track"  # the fused track: stamp, position, velocity, position covariance, status
    SUMMARY = "summary"
    INTAKE = "intake"  # what the ground took in, per stream: accepted, missed, dropped per cause
    FUSION = "fusion"  # the fusion's counts so far (fused, late, gated, ...), once a second


STREAMED = frozenset({LogKind.STATE, LogKind.DETECTION, LogKind.TRACK, LogKind.TARGET,
                      LogKind.TRUTH})
"""The kinds that come many times a second (2400 states and 1300 detections a second at 48
UAVs): written through the buffer, flushed every ``flush_every`` records; every other
record (a plan, a command, an event) is flushed at once."""


@dataclass(frozen=True)
class LogRecord:
    t: float
    kind: LogKind
    body: dict[str, Any]


class MissionLog:
    """Appends records to a JSON-lines file; safe to call from several threads."""

    def __init__(self, path: Path, flush_every: int = 200) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fh: IO[str] | None = path.open("w", encoding="utf-8")
        self._lock = threading.Lock()
        self._pending = 0
        self._flush_every = flush_every
        self.written = 0

    def write(self, t: float, kind: LogKind, body: BaseModel | dict[str, Any]) -> None:
        # a message body goes through pydantic's own serializer (Rust, a few microseconds;
        # the dict and json.dumps round cost ~5x that, for 2400 states a second at 48 UAVs)
        data = body.model_dump_json() if isinstance(body, BaseModel) else json.dumps(
            body, separators=(",", ":"))
        line = f'{{"t":{float(t)!r},"kind":"{kind.value}","body":{data}}}'
        with self._lock:
            if self._fh is None:
                return
            self._fh.write(line + "\n")
            self.written += 1
            self._pending += 1
            if self._pending >= self._flush_every or kind not in STREAMED:
                self._fh.flush()
                self._pending = 0

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def __enter__(self) -> MissionLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class ReadStats:
    records: int = 0
    malformed: int = 0


def read_log(path: Path, stats: ReadStats | None = None) -> Iterator[LogRecord]:
    """The records of a mission log, in file order; malformed lines are skipped, counted."""
    st = stats if stats is not None else ReadStats()
    with path.open(encoding="utf-8") as fh:
        for line in fh:
            try:
                raw = json.loads(line)
                rec = LogRecord(t=float(raw["t"]), kind=LogKind(raw["kind"]), body=raw["body"])
                if not isinstance(rec.body, dict):
                    raise TypeError("body is not an object")
            except (ValueError, KeyError, TypeError):
                st.malformed += 1
                continue
            st.records += 1
            yield rec
