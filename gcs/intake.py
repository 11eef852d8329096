"""Every UAV's states taken in by the ground in batches, on one thread at a fixed rate.

Every UAV's state comes to the ground at 50 Hz: 2400 a second at 48 UAVs. Taken by a
callback, Zenoh's thread calls into Python for every message (or every batch of the
messages that came together), each time on caches the other processes of a busy machine
have made cold (docs/companion.md, "The machine's share"). Here they wait in a ring inside
Zenoh (:meth:`protocol.transport.Transport.subscribe_drained`) and one thread drains it at
``intake_hz``, judging and handing on every message of the period together.

A state reaches the ground's fleet registry at most a period later than by a callback, and
its receive time (the registry's state age) is the drain's: the mission loop (``loop_hz``,
10 Hz) reads the registry at a tenth of the intake's rate, so it sees the same states as
before, each up to a period (20 ms) younger. The thread is its own, not the mission loop's,
because the loop stops for seconds while it plans (5.6 s for 48 slots): drained there,
those states would wait beyond the receive rules' ``max_age_s`` and be dropped as stale.

The detections stay on their callback: the fused estimate is what the swarm flies on, and
a drain at 50 Hz keeps a fixed phase to the swarm's own 50 Hz (the mock's steps, the
companions' ticks), so every detection of a run waits about the same part of a period, up
to all of it (tried: the fused latency p50 at 6 UAVs 26 and 20 ms against 8 and 8 ms, with
no CPU to gain there; docs/scale.md, "the ground's intake").
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from protocol.receive import Received
from protocol.transport import DrainedSubscription

log = logging.getLogger(__name__)


class Intake:
    """Drains ``sub`` every ``period_s`` on a thread of its own and hands each round's
    messages to ``sink``; :meth:`close` stops it. A sink's exception is logged once and
    counted (:attr:`errors`), and the intake goes on."""

    def __init__(self, sub: DrainedSubscription[Any],
                 sink: Callable[[list[Received[Any]]], None],
                 period_s: float, name: str = "ground intake") -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s {period_s} must be > 0")
        self._sub = sub
        self._sink = sink
        self.period_s = period_s
        self.rounds = 0  # drains so far
        self.errors = 0  # sink exceptions
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def drain(self) -> None:
        """One round: the subscription drained and what came given to the sink (the thread
        calls it every period)."""
        msgs = self._sub.drain()
        if msgs:
            try:
                self._sink(msgs)
            except Exception:
                self.errors += 1
                if self.errors == 1:
                    log.exception("%s: the sink of %s failed; further failures are counted",
                                  self._thread.name, self._sub.key_expr)
        self.rounds += 1

    def close(self) -> None:
        """Stop the thread after its round (a last round takes what came)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        next_at = time.monotonic()
        while True:
            self.drain()
            next_at += self.period_s
            now = time.monotonic()
            if next_at < now:  # fell behind (a starved machine): the next period from now
                next_at = now + self.period_s
            if self._stop.wait(next_at - now):
                self.drain()
                return
