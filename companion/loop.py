"""The companion's loop: when a companion ticks, and the one thread that runs the ticks.

A companion ticks (:meth:`companion.daemon.Companion.tick`) on every new position from its
autopilot (the link asks for positions at the control rate, and a tick right on one keeps
the latency from it to its setpoint small), never sooner than a quarter period after its
last tick (a burst of positions cannot speed the stream up), and at the latest 1.5 periods
after it (a silent autopilot still has its failsafes judged).

:func:`run_companions` runs any number of companions so, in the calling thread. It waits in
one ``select`` on every link's descriptor until the earliest tick or link chore is due,
reads what arrived (each link its own datagrams, :meth:`MavlinkLink.read`), and ticks every
companion that is due, in turn, reading again between ticks when the round has taken long
(``REREAD_S``), and reading a companion's own link just before its tick when the round's
read is older than ``FRESHEN_S``; then each ticked companion's report
(:meth:`Tickable.report`: the parts of a tick that feed neither its setpoint nor its state,
the detections and the status), again reading its own link first when the round's read is
older than ``FRESHEN_S`` and other companions ticked in the round, so that its detections
have the fixes of their exposures. In a fleet host the later companions' ticks so do not
wait for the earlier ones' detections, a seventh of a hosted tick (docs/companion.md,
"Where a hosted companion's tick goes"). An aircraft runs one (``Companion.run``), which
reports right after its tick. A fleet host for
simulation (:mod:`companion.host`) runs a dozen in one thread: the thread wakes for the
positions that arrived together and runs their ticks back to back, instead of a dozen loop
threads and a dozen receive threads that each wake and wait for the interpreter; the cost
is that the last of them sends its setpoint a dozen ticks after its position (measured:
docs/companion.md, "A fleet host's loop").

On a stop, each companion hands an airborne vehicle to its hold, and the loop keeps ticking
every one until none is still in formation (or ``STOP_TIMEOUT_S``), then closes them.
"""

from __future__ import annotations

import contextlib
import logging
import selectors
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from companion.link.base import VehicleLink

log = logging.getLogger(__name__)

EARLIEST = 0.25  # periods after a companion's last tick: the soonest it takes a position
LATEST = 1.5  # periods after its last tick: it ticks without one
WAKE_S = 0.05  # the longest wait: a stop is seen within it
STOP_TIMEOUT_S = 3.0  # streaming after a stop until the vehicles hold, at most
REREAD_S = 0.1
"""Within a round of ticks longer than this, the links are read again before the next tick:
a companion judges its autopilot (heard or lost, its position stale or not) on what has
arrived, not on what had arrived before a stalled companion's tick. Far longer than a
normal round (a host of 12 takes 10-20 ms on a loaded machine), where reading again cost
more than it gave: at 24 UAVs, re-reading after 5 ms measured a median 23.8 % of the
intervals late and the formation in 39.5 s over 4 runs, against 20.4 % and 24.4 s without
(docs/companion.md, "A fleet host's loop")."""


FRESHEN_S = 0.001
"""A companion ticked this long after the round's read of the links reads its own link first
(one non-blocking read, a few microseconds when it is empty): a position that came during the
ticks before it is in its tick. Its detections need it: a measurement is published with the
pose of the fixes around its exposure, and the mock, like an autopilot and a detector of the
same instant, sends the fix before the measurement, so a tick that polls the measurement
without the fix holds it for its next tick. Measured at 48 UAVs (hosts of 12, one run each,
take-off to landing): without this read, 30,236 times a measurement was held so, 12-19 ms
newer than the newest fix read (or that and a multiple of the 20 ms period), and a
detection left its companion 89 ms after its exposure (median; p90 168 ms); with it, 2,662
times, and 56 ms (p90 128 ms); docs/companion.md, "A fleet host's loop". A companion alone
in its round (always so for an aircraft's daemon) ticks right after the round's read and
reports right after its tick, and reads its link once a round: its tick takes over a
millisecond on a busy 2-core machine, and a second read after it found the socket empty
in nearly every round (0.86 reads a tick more, each a failed ``recvfrom``; measured with
``benchmarks/tick_costs_site``)."""


class Tickable(Protocol):
    """What the loop needs of a companion."""

    @property
    def link(self) -> VehicleLink:
        """Connected with ``receive_thread=False``: this loop reads it."""

    @property
    def period(self) -> float: ...

    def tick(self) -> None:
        """What feeds the setpoint and the state: the loop runs it first."""

    def report(self) -> None:
        """The rest of a tick (the detections, the status): after every tick of the round."""

    def begin_stop(self) -> None: ...

    @property
    def stopped(self) -> bool: ...

    def close(self) -> None: ...


@dataclass
class _Driven:
    companion: Tickable
    last_tick: float
    fresh: bool = False  # a position came since the last tick
    descriptor: tuple[int, int] | None = None  # registered for it: (fd, connection)
    refused: tuple[int, int] | None = None  # the selector refused it: said once, tried again

    def due(self) -> float:
        return self.last_tick + (EARLIEST if self.fresh else LATEST) * self.companion.period

    @property
    def link(self) -> VehicleLink:
        return self.companion.link


def run_companions(
    companions: Sequence[Tickable],
    stop: threading.Event,
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Run ``companions`` in this thread until ``stop``, then stop and close them all (closed
    as well if the loop fails, which it raises)."""
    now = clock()
    driven = [_Driven(c, now) for c in companions]
    try:
        with selectors.DefaultSelector() as selector:
            _loop(driven, selector, stop.is_set, clock)
            for d in driven:
                _guarded(d.companion.begin_stop, "stopping")
            deadline = clock() + STOP_TIMEOUT_S
            _loop(driven, selector,
                  lambda: clock() >= deadline or all(d.companion.stopped for d in driven),
                  clock)
    finally:  # also when the loop itself failed: no worker, link or session left open
        for d in driven:
            _guarded(d.companion.close, "closing")


def _loop(
    driven: list[_Driven], selector: selectors.BaseSelector, done: Callable[[], bool],
    clock: Callable[[], float],
) -> None:
    while not done():
        now = clock()
        wake = now + WAKE_S
        for d in driven:
            wake = min(wake, d.link.housekeeping(now), d.due())
            descriptor = d.link.descriptor()
            if descriptor != d.descriptor:  # opened, reopened or failed: wait on what it has
                _register(selector, d, descriptor)
        _read(selector, max(0.0, wake - clock()))
        read_at = clock()
        ticked = []
        for d in driven:
            now = clock()
            if now - read_at > REREAD_S:  # a long round: take in what came during it
                _read(selector, 0.0)
                read_at = now = clock()
            if now >= d.due():
                if now - read_at > FRESHEN_S and d.descriptor is not None:
                    d.link.read()  # what came during the ticks before this one
                d.last_tick, d.fresh = now, False
                d.companion.tick()
                ticked.append(d)
        together = len(ticked) > 1  # alone, a report follows its own tick directly
        for d in ticked:  # the rest of each tick, once the round's ticks are done
            if (together and clock() - read_at > FRESHEN_S and d.descriptor is not None
                    and d.link.read()):
                d.fresh = True  # a position for its next tick, its pose for the detections
            d.companion.report()


def _read(selector: selectors.BaseSelector, timeout_s: float) -> None:
    """Wait up to ``timeout_s`` for a readable link, then read every readable one."""
    for key, _ in selector.select(timeout_s):
        d: _Driven = key.data
        if d.link.read():
            d.fresh = True


def _register(
    selector: selectors.BaseSelector, d: _Driven, descriptor: tuple[int, int] | None
) -> None:
    if d.descriptor is not None:
        with contextlib.suppress(KeyError, ValueError, OSError):  # closed with its connection
            selector.unregister(d.descriptor[0])
    d.descriptor = None
    if descriptor is not None:
        try:
            selector.register(descriptor[0], selectors.EVENT_READ, d)
        except (KeyError, ValueError, OSError) as exc:  # tried again next round
            if descriptor != d.refused:  # logged once, not every round
                d.refused = descriptor
                log.warning("cannot wait on MAVLink descriptor %d (%s): tried again every "
                            "round, logged once", descriptor[0], exc)
            return
        d.descriptor, d.refused = descriptor, None


def _guarded(call: Callable[[], None], what: str) -> None:
    try:
        call()
    except Exception:
        log.exception("companion %s failed", what)
