"""Why a mission failed reaches the operator (issue 12): on the console after the summary
table, in summary.json and summary.md, and in the exit status of ``infoswarm launch``,
which runs here as a real process against a real router with no UAV in it."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.testing import KEYS
from gcs.missionlog import LogKind, LogRecord
from gcs.summary import summarize
from protocol.testing import LoopbackNet
from protocol.zenoh_settings import ZenohMode


def test_a_failed_phase_is_the_summary_failure_and_a_stopped_loop_says_so() -> None:
    failed = summarize([
        LogRecord(0.0, LogKind.EVENT, {"phase": "connect", "reason": "mission started"}),
        LogRecord(1.0, LogKind.EVENT, {"phase": "plan", "reason": "6 UAVs online"}),
        LogRecord(2.0, LogKind.EVENT, {"phase": "failed",
                                       "reason": "planning failed: Alg. 1 chose 1 UAV(s)"}),
    ])
    assert failed.outcome == "failed"
    assert failed.failure == "planning failed: Alg. 1 chose 1 UAV(s)"
    assert failed.reasons() == ["planning failed: Alg. 1 chose 1 UAV(s)"]
    stopped = summarize([
        LogRecord(0.0, LogKind.EVENT, {"phase": "connect", "reason": "mission started"}),
        LogRecord(9.0, LogKind.EVENT, {"phase": "track", "reason": "every UAV within"}),
    ])
    assert stopped.failure is not None and "stopped in phase 'track'" in stopped.failure
    done = summarize([LogRecord(0.0, LogKind.EVENT, {"phase": "done", "reason": "landed"})])
    assert done.failure is None and done.reasons() == []


@pytest.fixture
def router() -> Iterator[str]:
    net = LoopbackNet(KEYS)
    net.listener(None, mode=ZenohMode.ROUTER)
    try:
        yield net.endpoint
    finally:
        net.close_all()


def test_launch_prints_why_it_failed_and_exits_1(router: str, tmp_path: Path) -> None:
    config = tmp_path / "mission.toml"
    config.write_text(f'[gcs]\nmission = "{KEYS.mission}"\n'
                      f'[gcs.zenoh]\nmode = "client"\nconnect = ["{router}"]\n'
                      '[gcs.phases]\nuavs_expected = 2\nuavs_min = 1\n'
                      'connect_timeout_s = 1.0\n')
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "infoswarm.cli", "launch", "--config", str(config), "--no-live",
         "--out", str(out), "--timeout", "60"],
        capture_output=True, text=True, timeout=120,
    )
    why = "only 0 UAVs online after 1 s (need 1)"
    assert run.returncode == 1, run.stdout + run.stderr
    console = " ".join(run.stdout.split())  # rich wraps long lines
    assert f"mission did not succeed: {why}" in console
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "failed" and summary["failure"] == why
    assert summary["reasons"] == [why]
    assert f"Verdict: {why}" in (out / "summary.md").read_text()
