"""A process's threads sampled for ``benchmarks/stalls.py``: every ``PERIOD_S``, each
thread's CPU time run and time waited runnable (``/proc/self/task/<tid>/schedstat``), and in
a companion process its ticks and Zenoh puts so far; when a fleet host's loop has not ticked
for ``STALL_S``, its thread's Python stack, state and wait channel, once a spell. Written
as ``<pid>.json`` into the folder given, every ``DUMP_EVERY_S`` and at exit. Diagnostic,
not for flight: the wrapping costs a function call per tick, put and message judged."""

from __future__ import annotations

import atexit
import functools
import json
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

PERIOD_S = 0.05
STALL_S = 0.3
DUMP_EVERY_S = 20.0  # besides the dump at exit: each dump of a host's samples costs ~50 ms
TASKS = "/proc/self/task"


def _read(path: str) -> str:
    try:
        with open(path) as fh:
            return fh.read().strip()
    except OSError:  # the thread has ended
        return ""


class Sampler:
    def __init__(self, out: Path) -> None:
        self.path = out / f"{os.getpid()}.json"
        self.uavs: set[int] = set()
        self.ticks = 0
        self.puts = 0
        self.judged = 0  # messages judged by the receive rules (decoded, in a fleet host)
        self.last_tick = 0.0
        self.loop_tid: int | None = None
        self.loop_ident: int | None = None
        self.names: dict[int, str] = {}
        self.samples: list[list[Any]] = []
        self.stalls: list[dict[str, Any]] = []
        self._captured_for = -1.0
        self._stop = threading.Event()
        self._lock = threading.Lock()  # the sampling thread and the dump at exit

    # ---- hooks -------------------------------------------------------------------------

    def hook_companions(self) -> None:
        """Count the ticks and puts of the companion code in this process (if any)."""
        from companion.daemon import Companion
        from protocol.receive import ReceiveRules
        from protocol.transport import Publisher

        tick, put, judge = Companion.tick, Publisher.put, ReceiveRules._judge
        sampler = self

        @functools.wraps(tick)
        def counted_tick(companion: Any) -> None:
            if sampler.loop_tid is None:
                sampler.loop_tid = threading.get_native_id()
                sampler.loop_ident = threading.get_ident()
            sampler.uavs.add(companion.settings.uav_id)
            sampler.ticks += 1
            sampler.last_tick = time.monotonic()
            tick(companion)

        @functools.wraps(put)
        def counted_put(publisher: Any, *args: Any, **kwargs: Any) -> Any:
            sampler.puts += 1
            return put(publisher, *args, **kwargs)

        @functools.wraps(judge)
        def counted_judge(rules: Any, *args: Any, **kwargs: Any) -> Any:
            sampler.judged += 1
            return judge(rules, *args, **kwargs)

        Companion.tick = counted_tick  # type: ignore[method-assign,assignment]
        Publisher.put = counted_put  # type: ignore[method-assign,assignment]
        ReceiveRules._judge = counted_judge  # type: ignore[method-assign,assignment]

    # ---- sampling ----------------------------------------------------------------------

    def sample(self) -> None:
        with self._lock:
            self._sample()

    def _sample(self) -> None:
        now = time.monotonic()
        threads = []
        for name in os.listdir(TASKS):
            tid = int(name)
            stat = _read(f"{TASKS}/{tid}/schedstat").split()
            if len(stat) < 2:
                continue
            if tid not in self.names:
                self.names[tid] = _read(f"{TASKS}/{tid}/comm")
            threads.append([tid, int(stat[0]), int(stat[1])])
        self.samples.append([now, self.ticks, self.puts, threads, self.judged])
        if (self.loop_tid is not None and now - self.last_tick > STALL_S
                and self._captured_for != self.last_tick):
            self._captured_for = self.last_tick
            self.stalls.append(self._capture(now))

    def _capture(self, now: float) -> dict[str, Any]:
        frame = sys._current_frames().get(self.loop_ident or 0)
        stack = ([f"{Path(f.filename).name}:{f.lineno} {f.name}"
                  for f in traceback.extract_stack(frame)][-10:] if frame else [])
        stat = _read(f"{TASKS}/{self.loop_tid}/stat")
        state = stat.rsplit(")", 1)[-1].split()[0] if stat else "?"
        return {"t": now, "since_tick": now - self.last_tick, "state": state,
                "wchan": _read(f"{TASKS}/{self.loop_tid}/wchan"), "stack": stack}

    def dump(self) -> None:
        with self._lock:
            for thread in threading.enumerate():  # Python's names for its own threads
                if thread.native_id in self.names:
                    self.names[thread.native_id] = thread.name.split(",")[0][:24]
            data = json.dumps({"pid": os.getpid(), "argv": sys.argv, "uavs": sorted(self.uavs),
                               "loop_tid": self.loop_tid, "names": self.names,
                               "samples": self.samples, "stalls": self.stalls})
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(data)
            tmp.replace(self.path)

    def start(self, at_exit: bool = True) -> None:
        """Sample in a thread of its own until :meth:`stop` (dumped at the process's exit
        too, if ``at_exit``)."""
        def run() -> None:
            next_dump = time.monotonic() + DUMP_EVERY_S
            while not self._stop.wait(PERIOD_S):
                self.sample()
                if time.monotonic() >= next_dump:
                    next_dump += DUMP_EVERY_S
                    self.dump()

        threading.Thread(target=run, name="stall-sampler", daemon=True).start()
        if at_exit:
            atexit.register(self.dump)

    def stop(self) -> None:
        """Stop sampling and write what was sampled."""
        self._stop.set()
        self.dump()
