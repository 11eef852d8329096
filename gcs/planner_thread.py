"""The ground's planning on a thread of its own, at a lower scheduling priority.

Planning is the ground's one long computation: the first plan of 48 slots takes about 12 s
on the loaded 2-core machine (Alg. 1, Alg. 2's sector heuristic, the report's
hemispherical baselines), a re-plan about a second. On a computer that also runs flight
software (a fleet host's companions in simulation; a ground station that relays), a
planner at normal priority takes a whole core from the 50 Hz loops for that long: measured
in an earlier 48-UAV demo, every companion of a host stalled 0.7-1.3 s at once, in turn,
while the first plan was computed. The mission loop waits for the plan either way (a
mission has nothing else to do while it plans: nothing flies before the first plan, and
a re-plan is for a fleet that changed); what the lower priority changes is who gets the
CPU meanwhile: everything else first, the planner what is left.

On Linux the nice value is per thread (``setpriority(PRIO_PROCESS, tid)``), so only the
planning thread is lowered, and raising a thread's nice needs no privilege. Elsewhere, and
with ``nice`` 0, the planner runs on its thread at the process's priority.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")

MAX_NICE = 19  # Linux's lowest priority


def thread_nice() -> int:
    """The calling thread's nice value (Linux: its own; elsewhere: the process's)."""
    who = threading.get_native_id() if sys.platform == "linux" else 0
    return os.getpriority(os.PRIO_PROCESS, who)


class PlannerThread:
    """Runs a computation on one worker thread ``nice`` steps below the caller's priority,
    and waits for it: :meth:`run` returns its result or raises its exception."""

    def __init__(self, nice: int) -> None:
        if not 0 <= nice <= MAX_NICE:
            raise ValueError(f"nice must be in 0..{MAX_NICE}, not {nice}")
        self.nice = nice
        self._base = thread_nice()
        self._pool = ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="planner", initializer=self._lower
        )

    def _lower(self) -> None:
        if self.nice == 0 or sys.platform != "linux":
            return
        wanted = min(MAX_NICE, self._base + self.nice)
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), wanted)
        except OSError as exc:  # a sandbox may refuse it: plan at the process's priority
            log.warning("cannot lower the planner's priority to nice %d (%s)", wanted, exc)

    def run(self, fn: Callable[..., T], *args: object, **kwargs: object) -> T:
        return self._pool.submit(fn, *args, **kwargs).result()

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
