"""On the demo's one machine the companions yield to the ground service: their processes,
every thread they make and (under Linux's autogroup) their scheduling groups run at
``DemoSettings.companion_nice``; the other children do not."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from gcs.demo import DemoSettings, DemoStack
from infoswarm.scheduling import autogroup_enabled, group_nice

# a child that reports its own nice and a thread's made after it started (as Zenoh's are)
REPORT = """
import os, threading, time
t = threading.Thread(target=lambda: print("thread", os.getpriority(os.PRIO_PROCESS, 0)))
t.start(); t.join()
print("main", os.getpriority(os.PRIO_PROCESS, 0), flush=True)
time.sleep(60)
"""


def _report(log: Path) -> dict[str, int]:
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        words = dict(line.split() for line in log.read_text().splitlines() if line)
        if "main" in words:
            return {k: int(v) for k, v in words.items()}
        time.sleep(0.05)
    raise AssertionError(f"no report in {log}: {log.read_text()!r}")


def test_companions_their_threads_and_groups_run_at_the_companion_nice(tmp_path: Path) -> None:
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    nice = max(ours, 7)  # raising needs no privilege; the test's own may be raised already
    with DemoStack(DemoSettings(uavs=2, secure=False, companion_nice=nice), tmp_path) as stack:
        companion = stack.spawn("companion-0", [sys.executable, "-c", REPORT], nice=nice)
        other = stack.spawn("mock", [sys.executable, "-c", REPORT])
        assert _report(tmp_path / "logs" / "companion-0.log") == {"thread": nice, "main": nice}
        assert _report(tmp_path / "logs" / "mock.log") == {"thread": ours, "main": ours}
        said = stack.companion_priority()
        if autogroup_enabled():
            assert group_nice(companion.proc.pid) == nice
            assert group_nice(other.proc.pid) == 0  # a new session's group: the default
            assert said == (f"at nice {nice}, their scheduling groups at {nice}: the ground "
                            "service runs first")
        else:
            assert said == f"at nice {nice}: the ground service runs first"


def test_the_demos_own_priority_says_nothing(tmp_path: Path) -> None:
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    with DemoStack(DemoSettings(uavs=2, secure=False, companion_nice=None), tmp_path) as stack:
        stack.spawn("companion-0", [sys.executable, "-c", REPORT],
                    nice=stack.settings.companion_nice)
        assert _report(tmp_path / "logs" / "companion-0.log") == {"thread": ours, "main": ours}
        assert stack.companion_priority() == ""
