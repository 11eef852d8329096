"""A pymavlink ground station and a setpoint streamer for the mock vehicle's tests."""

from __future__ import annotations

import math
import threading
import time
from types import TracebackType
from typing import Any

from pymavlink import mavutil

NAN = math.nan
# type_mask of a velocity-only setpoint with yaw: ignore position, acceleration, yaw rate
VELOCITY_MASK = 0b0000_1001_1100_0111


class Client:
    """A pymavlink ground station listening where the mock sends (udpin on P+i)."""

    def __init__(self, port: int, target_system: int = 1, url: str | None = None) -> None:
        self.conn: Any = mavutil.mavlink_connection(
            url or f"udpin:127.0.0.1:{port}", source_system=245, source_component=190
        )
        self.target = target_system
        self._lock = threading.Lock()

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def wait(self, msg_type: str, timeout: float = 5.0, **match: Any) -> Any:
        """The next message of ``msg_type`` whose fields equal ``match``, or fail."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type=msg_type, blocking=True, timeout=0.1)
            if msg is not None and all(getattr(msg, k) == v for k, v in match.items()):
                return msg
        raise AssertionError(f"no {msg_type} {match} within {timeout} s")

    def command(self, command: int, *params: float, timeout: float = 3.0) -> int:
        """Send COMMAND_LONG, return the result of its COMMAND_ACK."""
        p = [*params, *([0.0] * (7 - len(params)))]
        with self._lock:
            self.conn.mav.command_long_send(self.target, 1, command, 0, *p)
        return int(self.wait("COMMAND_ACK", timeout, command=command).result)

    def velocity(self, vn: float, ve: float, vd: float, yaw: float = 0.0) -> None:
        with self._lock:
            self.conn.mav.set_position_target_local_ned_send(
                0,
                self.target,
                1,
                1,
                VELOCITY_MASK,
                NAN,
                NAN,
                NAN,
                vn,
                ve,
                vd,
                NAN,
                NAN,
                NAN,
                yaw,
                NAN,
            )


class Streamer:
    """Streams a velocity setpoint at ``rate`` Hz from a thread until stopped."""

    def __init__(self, client: Client, rate: float = 50.0) -> None:
        self.client = client
        self.period = 1.0 / rate
        self.v = (0.0, 0.0, 0.0)
        self.sent = 0
        self.last_sent = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.client.velocity(*self.v)
            self.sent += 1
            self.last_sent = time.monotonic()
            next_t += self.period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def __enter__(self) -> Streamer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> float:
        """Stop streaming; returns the wall time of the last setpoint sent."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        return self.last_sent
