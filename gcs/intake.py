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

The detections cannot wait for a clock: the fused estimate is what the swarm flies on, and
a drain at 50 Hz keeps a fixed phase to the swarm's own 50 Hz (the mock's steps, the
companions' ticks), so every detection of a run waits about the same part of a period, up
to all of it (tried: the fused latency p50 at 6 UAVs 26 and 20 ms against 8 and 8 ms, with
no CPU to gain there; docs/scale.md, "the ground's intake"). They come in bursts instead: a
host of companions reports its round's detections together, and single companions tick on
the mock's step. :class:`BurstIntake` waits in Zenoh's ring for the first message of a
burst (the GIL released), lets the rest of it come for ``gather_s``, and hands on what came
together: one wake-up a burst, each message at most ``gather_s`` later than by a callback.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from protocol.receive import Received
from protocol.transport import DrainedSubscription

log = logging.getLogger(__name__)


class _Feeder(ABC):
    """A thread that hands ``sub``'s messages to ``sink``; a sink's exception is logged
    once and counted (:attr:`errors`), and it goes on."""

    def __init__(self, sub: DrainedSubscription[Any],
                 sink: Callable[[list[Received[Any]]], None], name: str) -> None:
        self._sub = sub
        self._sink = sink
        self.rounds = 0  # drains so far
        self.errors = 0  # sink exceptions
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _hand(self, msgs: list[Received[Any]]) -> None:
        if msgs:
            try:
                self._sink(msgs)
            except Exception:
                self.errors += 1
                if self.errors == 1:
                    log.exception("%s: the sink of %s failed; further failures are counted",
                                  self._thread.name, self._sub.key_expr)
        self.rounds += 1

    @abstractmethod
    def _run(self) -> None: ...


class Intake(_Feeder):
    """Drains ``sub`` every ``period_s`` on a thread of its own and hands each round's
    messages to ``sink``; :meth:`close` stops it."""

    def __init__(self, sub: DrainedSubscription[Any],
                 sink: Callable[[list[Received[Any]]], None],
                 period_s: float, name: str = "ground intake") -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s {period_s} must be > 0")
        super().__init__(sub, sink, name)
        self.period_s = period_s

    def drain(self) -> None:
        """One round: the subscription drained and what came given to the sink (the thread
        calls it every period)."""
        self._hand(self._sub.drain())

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


class BurstIntake(_Feeder):
    """Waits for ``sub``'s first message, takes what else comes in the next ``gather_s``,
    and hands them to ``sink`` together, on a thread of its own. :meth:`close` undeclares
    the subscription (which ends the wait) and stops the thread: the subscription is its
    own to close."""

    def __init__(self, sub: DrainedSubscription[Any],
                 sink: Callable[[list[Received[Any]]], None],
                 gather_s: float, name: str = "ground burst intake") -> None:
        if not 0.0 <= gather_s <= 1.0:
            raise ValueError(f"gather_s {gather_s} must be in [0, 1] s")
        super().__init__(sub, sink, name)
        self.gather_s = gather_s

    def close(self) -> None:
        self._stop.set()
        self._sub.close()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            first = self._sub.wait()
            if first is None:
                return
            if self.gather_s > 0.0:
                time.sleep(self.gather_s)
            self._hand(self._sub.drain([first]))
