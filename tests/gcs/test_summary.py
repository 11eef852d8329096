"""Mission log round trip and the summary against a synthetic flight with known answers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.missionlog import LogKind, MissionLog, ReadStats, read_log
from gcs.summary import summarize

OFFSETS = {1: np.array([6.0, 0.0, 0.0]), 2: np.array([-6.0, 0.0, 0.0])}
V_T = np.array([0.5, 0.3, 0.0])


def write_flight(path: Path) -> None:
    """Two UAVs close their slot error as exp(-t/2) from 4 m, then track for 20 s."""
    with MissionLog(path) as log:
        plan = {"plan": {"plan_id": "p1", "slots": [
            {"index": i, "sensor": "camera", "offset": list(o), "uav_id": u}
            for i, (u, o) in enumerate(OFFSETS.items())]}}
        log.write(0.0, LogKind.PLAN, plan)
        log.write(0.0, LogKind.EVENT, {"phase": "formation", "reason": "go"})
        log.write(0.0, LogKind.TARGET, {"stamp": 0.0, "position": [0, 0, 10],
                                        "velocity": list(V_T)})
        dt = 0.02
        for k in range(int(30 / dt)):
            t = k * dt
            p_t = np.array([0.0, 0.0, 10.0]) + V_T * t
            for u, off in OFFSETS.items():
                err = 4.0 * math.exp(-t / 2.0)
                pos = p_t + off + np.array([0.0, 0.0, err])
                vel = V_T + np.array([0.0, 0.0, -err / 2.0])
                log.write(t, LogKind.STATE, {"uav_id": u, "position": list(pos),
                                             "velocity": list(vel), "stamp": t})
            if k == int(10 / dt):
                log.write(t, LogKind.EVENT, {"phase": "track", "reason": "converged"})
        for u in OFFSETS:
            log.write(30.0, LogKind.STATUS, {"uav_id": u, "lifecycle": "landed",
                                             "armed": False, "failsafe": "none"})
        log.write(30.0, LogKind.STATUS, {"uav_id": 2, "lifecycle": "landed", "armed": False,
                                         "failsafe": "none"})
        log.write(30.0, LogKind.EVENT, {"phase": "done", "reason": "landed"})


def test_summary_of_a_known_flight(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    write_flight(path)
    with path.open("a") as fh:
        fh.write("{not json\n")
    stats = ReadStats()
    s = summarize(read_log(path, stats))
    assert stats.malformed == 1
    assert s.uavs == [1, 2] and s.plan_id == "p1" and s.outcome == "success"
    # error 4 exp(-t/2) <= 0.5 at t = 2 ln 8 = 4.159 s; frames of 0.1 s
    assert s.time_to_converge_s == pytest.approx(2 * math.log(8), abs=0.11)
    # tracking from t = 10: the worst error is at its start
    assert s.worst_tracking_error_m == pytest.approx(4 * math.exp(-5.0), abs=0.01)
    assert s.min_separation_m == pytest.approx(12.0, abs=1e-6)
    # E_total = 2 UAVs * int_0^30 |d/dt(-2 e^{-t/2})|^2 dt = 2 * int e^{-t} dt ~= 2
    assert s.e_total == pytest.approx(2.0, rel=0.02)
    assert s.landed_disarmed == {1: True, 2: True}
    again = summarize(read_log(path))
    assert again == s
