"""Where detections come from: the :class:`DetectionSource` interface and its UDP source.

:class:`UdpDetectionSource` is the documented local interface (docs/perception.md): a
non-blocking UDP socket on ``127.0.0.1:<port>`` that the companion's control loop drains on
each tick. A datagram is dropped and counted, never handed on, when it is

``oversized``    longer than ``max_datagram_bytes``,
``stale_unread`` in the socket longer than ``max_wait_s`` by the kernel's receive stamp
                 (:mod:`companion.link.arrival`): dropped unread, since its exposure came
                 before its arrival and the publisher would drop it as older than its
                 ``max_age_s`` after decoding it. So a companion that fell behind (a fleet
                 host starved for half a second) does not decode a backlog it cannot use,
``malformed``    not a :class:`~companion.sensing.datagram.DetectorDatagram` (not JSON, a
                 field missing or out of range, NaN, a covariance that is not
                 positive-definite, an unknown field, another version),
``implausible``  a measurement the ground would refuse
                 (:func:`protocol.detection_rules.measurement_problem`: a pixel outside the
                 image, a range beyond the LiDAR's),
``flooded``      beyond ``max_per_poll`` in one drain (left in the socket's buffer for the
                 next tick, not counted; the kernel drops what overflows the buffer).
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from pydantic import ValidationError

from companion.link.arrival import ArrivalStamps
from companion.sensing.datagram import DetectorDatagram
from infoswarm.domain.detection import CameraMeasurement, LidarMeasurement
from protocol.detection_rules import DetectionLimits, measurement_problem

log = logging.getLogger(__name__)

LOCALHOST = "127.0.0.1"


@dataclass(frozen=True, slots=True)
class SensedMeasurement:
    """A measurement and its exposure time, as a detector reports it."""

    exposure_unix: float
    measurement: CameraMeasurement | LidarMeasurement


class DetectionSource(Protocol):
    """A detector's output, polled by the control loop (never blocks)."""

    def poll(self) -> list[SensedMeasurement]:
        """What arrived since the last poll, in arrival order."""

    def dropped(self) -> Mapping[str, int]:
        """Inputs refused so far, per cause."""

    def close(self) -> None: ...


class UdpDetectionSource:
    """JSON datagrams on ``host:port`` (``port`` 0: a free one, see :attr:`port`)."""

    def __init__(
        self, port: int, limits: DetectionLimits, *, max_datagram_bytes: int = 1024,
        max_per_poll: int = 64, host: str = LOCALHOST, max_wait_s: float = math.inf,
    ) -> None:
        self.limits = limits
        self.max_datagram_bytes = max_datagram_bytes
        self.max_per_poll = max_per_poll
        self.max_wait_s = max_wait_s
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self.port: int = self._sock.getsockname()[1]
        self._fd = self._sock.fileno()
        self._stamps = ArrivalStamps(clock=time.time)  # arrivals on the local clock
        if max_wait_s < math.inf:
            self._stamps.enable(self._fd)
        self._dropped: Counter[str] = Counter()
        self.received = 0

    def poll(self) -> list[SensedMeasurement]:
        out: list[SensedMeasurement] = []
        limit = self.max_datagram_bytes
        for _ in range(self.max_per_poll):
            try:
                data = self._sock.recv(limit + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ECONNREFUSED reported for an earlier send: none here
                self._drop("socket_error", str(exc))
                break
            self.received += 1
            if len(data) > limit:
                self._drop("oversized", f"more than {limit} bytes")
                continue
            if self.max_wait_s < math.inf:
                now = time.time()
                waited = now - self._stamps.arrived(self._fd, now)
                if waited > self.max_wait_s:
                    self._drop("stale_unread", f"{waited:.3f} s in the socket")
                    continue
            try:
                d = DetectorDatagram.model_validate_json(data)
            except ValidationError as exc:
                first = exc.errors()[0]
                where = ".".join(str(p) for p in first["loc"]) or "<datagram>"
                self._drop("malformed", f"{where}: {first['msg']}")
                continue
            problem = measurement_problem(d.measurement, self.limits)
            if problem:
                self._drop("implausible", problem)
                continue
            out.append(SensedMeasurement(d.exposure_unix, d.measurement))
        return out

    def _drop(self, cause: str, detail: str) -> None:
        self._dropped[cause] += 1
        if self._dropped[cause] == 1:
            log.warning("detector datagram dropped: %s (%s); further ones are only counted",
                        cause, detail)

    def dropped(self) -> Mapping[str, int]:
        return dict(self._dropped)

    def close(self) -> None:
        self._sock.close()
