"""Autopilot commands off the control loop: one worker thread, one job at a time.

A MAVLink command blocks until its COMMAND_ACK (up to attempts x timeout); the setpoint
stream must not stop meanwhile (PX4 leaves offboard when it does), so the daemon hands
commands to this worker and collects the results on its next tick. The worker only calls
the link; every decision stays with the daemon's loop.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from companion.link.base import CommandOutcome, CommandResult, FlightMode, VehicleLink
from companion.settings import Flavour

log = logging.getLogger(__name__)


class JobKind(StrEnum):
    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"  # arm if needed, then the autopilot's takeoff
    MODE = "mode"


@dataclass(frozen=True)
class Job:
    kind: JobKind
    mode: FlightMode | None = None
    altitude_m: float | None = None
    command_id: str | None = None  # the mission command to acknowledge when done


@dataclass(frozen=True)
class JobDone:
    job: Job
    result: CommandResult
    finished_at: float  # monotonic seconds


class CommandWorker:
    """Runs :class:`Job` s on the link in order, on its own thread."""

    def __init__(
        self, link: VehicleLink, flavour: Flavour, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._link = link
        self._flavour = flavour
        self._clock = clock
        self._jobs: queue.Queue[Job | None] = queue.Queue()
        self._done: queue.Queue[JobDone] = queue.Queue()
        self._pending = 0
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._work, name="commands", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        with self._lock:
            return self._pending > 0

    def submit(self, job: Job) -> None:
        with self._lock:
            self._pending += 1
        self._jobs.put(job)

    def finished(self) -> list[JobDone]:
        """The jobs done since the last call (the control loop asks every tick)."""
        out: list[JobDone] = []
        if self._done.empty():  # nearly always: no exception raised and caught per tick
            return out
        while True:
            try:
                out.append(self._done.get_nowait())
            except queue.Empty:
                return out

    def close(self, timeout_s: float = 5.0) -> None:
        self._jobs.put(None)
        self._thread.join(timeout=timeout_s)

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                result = self._run(job)
            except Exception as exc:  # a failed link call is a failed job, not a dead worker
                log.exception("command %s failed", job.kind)
                result = CommandResult(job.kind.value, CommandOutcome.REJECTED, str(exc))
            self._done.put(JobDone(job, result, self._clock()))
            with self._lock:
                self._pending -= 1

    def _run(self, job: Job) -> CommandResult:
        link = self._link
        if job.kind is JobKind.ARM:
            return link.arm()
        if job.kind is JobKind.DISARM:
            return link.disarm()
        if job.kind is JobKind.MODE:
            assert job.mode is not None
            return link.set_mode(job.mode)
        assert job.altitude_m is not None
        if not link.telemetry().armed:
            armed = link.arm()
            if not armed.ok:
                return armed
        if self._flavour is Flavour.ARDUPILOT:
            guided = link.set_mode(FlightMode.TAKEOFF)  # Copter climbs inside GUIDED
            if not guided.ok:
                return guided
        return link.takeoff(job.altitude_m)
