"""The six-UAV demo against mock vehicles, as an operator runs it, and its log replayed."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_run import run_demo
from gcs.missionlog import LogKind, read_log
from infoswarm.columns import LANDING_VARIANT


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_six_uav_demo_flies_converges_lands_and_replays(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    with (tmp_path / "console.txt").open("w") as screen:
        console = Console(file=screen, width=120)
        # landing columns 7 m apart: wider than the six-UAV formation's 5.9 m, so the
        # mission flies its landing formation before the land command (gcs.landing)
        result = run_demo(DemoSettings(uavs=6, duration_s=15.0), out, live=False,
                          console=console, overrides=["phases.landing.clearance_m=7.0"])
    s = result.summary
    assert s is not None
    assert result.ok, result.reasons
    # the companions yield to the ground on this one machine, and the operator is told
    told = (tmp_path / "console.txt").read_text()
    assert "companions: 6 companion processes" in told and "at nice 10" in told, told
    # every UAV of the plan within 0.5 m of its slot, at the time the report states
    assert s.time_to_converge_s is not None and s.time_to_converge_s < 120.0
    assert s.min_separation_m is not None and s.min_separation_m >= 2.0
    assert s.landed_disarmed and all(s.landed_disarmed.values())
    assert len(s.uavs) >= 4
    # the landing formation was flown, reached, and each UAV came down in its own column
    records = list(read_log(out / "mission.jsonl"))
    # the arm phase starts when the plan is out, not when its planning began (the plan's
    # created_unix): at 48 UAVs planning takes seconds, which the arm phase's time is not
    first_plan = next(r for r in records if r.kind is LogKind.PLAN)
    arm = next(r for r in records if r.kind is LogKind.EVENT and r.body["phase"] == "arm")
    assert arm.t > first_plan.body["plan"]["created_unix"]
    assert first_plan.t > first_plan.body["plan"]["created_unix"]
    variants = [r.body["plan"]["variant"] for r in records if r.kind is LogKind.PLAN]
    assert variants[-1] == LANDING_VARIANT and variants.count(LANDING_VARIANT) == 1
    notices = [str(r.body["reason"]) for r in records if r.kind is LogKind.NOTICE]
    assert any(n.startswith("in landing columns after") for n in notices), notices
    last: dict[int, tuple[float, float]] = {}
    for r in records:
        if r.kind is LogKind.STATE:
            last[int(r.body["uav_id"])] = (r.body["position"][0], r.body["position"][1])
    ground = [last[u] for u in s.uavs]
    apart = min(math.dist(a, b) for a, b in itertools.combinations(ground, 2))
    assert apart >= 7.0 - 2 * 1.0, apart  # the clearance, less each one's tolerance
    # what the ground took in, as its receive rules counted it: every state it accepted is
    # in the log, and hardly any was lost on the way
    intake = s.ground_intake
    states = sum(1 for r in records if r.kind is LogKind.STATE)
    assert intake["states"]["accepted"] == states > 0, intake["states"]
    assert intake["states"]["missed"] <= 0.01 * states and not intake["states"]["dropped"]
    logged = sum(1 for r in records if r.kind is LogKind.DETECTION)
    assert intake["detections"]["accepted"] >= logged > 0  # the fusion drops the too-late
    for name in ("mission.jsonl", "summary.json", "summary.md", "trajectories.png",
                 "slot_errors.png", "plan/plan.json", "plan/report.md",
                 "plan/coverage_rose.png"):
        assert (out / name).is_file(), name
    # the log replays into the same summary
    replay = subprocess.run(
        [sys.executable, "-m", "infoswarm.cli", "report", str(out / "mission.jsonl"),
         "--out", str(tmp_path / "replay")],
        capture_output=True, text=True, timeout=120,
    )
    assert replay.returncode == 0, replay.stderr
    assert "Mission summary" in replay.stdout
    flown = json.loads((out / "summary.json").read_text())
    replayed = json.loads((tmp_path / "replay" / "report_summary.json").read_text())
    assert replayed == flown
