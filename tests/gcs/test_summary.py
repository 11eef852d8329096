"""Mission log round trip and the summary against a synthetic flight with known answers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.missionlog import LogKind, MissionLog, ReadStats, read_log
from gcs.runner import id_ranges, summary_rows
from gcs.summary import (
    Flight,
    MissionSummary,
    late_intervals,
    loop_rates,
    min_separation,
    missed_share,
    state_intervals,
    summarize,
)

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


def _flight(tracks: dict[int, list[tuple[float, np.ndarray]]]) -> Flight:
    f = Flight()
    for uav, states in tracks.items():
        f.states[uav] = [(t, p, np.zeros(3)) for t, p in states]
    return f


def test_separation_is_taken_at_one_instant_not_across_a_late_loops_frame() -> None:
    # two UAVs 2.2 m apart in line, both flying at 5 m/s along x (a formation following its
    # target); the leading UAV's loop is late: one state per 0.1 s frame, 5 ms into it. The
    # last positions of a frame are then 75 ms or more apart: 2.2 - 5 * 0.075 = 1.825 m or
    # less, under d_sep (2 m), never flown.
    late_lead = [(t, np.array([5.0 * t + 2.2, 0.0, 10.0])) for t in np.arange(0.005, 10.0, 0.1)]
    follower = [(t, np.array([5.0 * t, 0.0, 10.0])) for t in np.arange(0.0, 10.0, 0.02)]
    f = _flight({1: late_lead, 2: follower})
    frames = [fr for fr in f.frames().values() if len(fr) == 2]
    assert min(float(np.linalg.norm(fr[1] - fr[2])) for fr in frames) <= 1.825 + 1e-9
    assert min_separation(f) == pytest.approx(2.2, abs=1e-9)


def test_a_close_pass_between_two_states_is_found() -> None:
    # head-on at 5 m/s each, 1.0 m apart sideways; they pass at t = 5.005 s, between states
    # (UAV 1 reports on even 10 ms steps, UAV 2 on odd ones): the closest approach is 1.0 m
    one = [(t, np.array([5.0 * (t - 5.005), 0.0, 10.0])) for t in np.arange(0.0, 10.0, 0.02)]
    two = [(t, np.array([-5.0 * (t - 5.005), 1.0, 10.0])) for t in np.arange(0.01, 10.0, 0.02)]
    got = min_separation(_flight({1: one, 2: two}))
    # at a state 5 ms from the pass: sqrt(1 + (10 m/s * 5 ms)^2), 1.25 mm above the closest
    assert got is not None and got == pytest.approx(math.hypot(1.0, 0.05), abs=1e-9)
    assert 1.0 <= got < 1.0 + 0.002


def test_separation_is_not_interpolated_across_a_silence() -> None:
    # UAV 2 silent for 2 s while UAV 1 flies through where a straight line would put it
    one = [(t, np.array([0.0, 5.0 * (t - 5.0), 10.0])) for t in np.arange(0.0, 10.0, 0.02)]
    two = [(t, np.array([0.0, 20.0 if t < 5 else -20.0, 10.0]))
           for t in (*np.arange(0.0, 4.0, 0.02), *np.arange(6.0, 10.0, 0.02))]
    got = min_separation(_flight({1: one, 2: two}))
    assert got is not None and got > 9.9


def test_the_grounds_intake_is_read_from_its_last_record(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    with MissionLog(path) as log:
        log.write(0.0, LogKind.INTAKE, {"states": {"accepted": 5, "missed": 5, "dropped": {}}})
        log.write(9.0, LogKind.INTAKE, {
            "states": {"accepted": 997, "missed": 3, "dropped": {"stale": 2}},
            "detections": {"accepted": 0, "missed": 0, "dropped": {}}})
    s = summarize(read_log(path))
    assert s.ground_intake["states"]["accepted"] == 997
    assert missed_share(s.ground_intake, "states") == pytest.approx(0.003)
    assert missed_share(s.ground_intake, "detections") is None  # none sent: no share
    assert missed_share(s.ground_intake, "acks") is None  # no record of it
    row = dict(summary_rows(s))["taken in by the ground"]
    assert row.startswith("states 997 (0.30 % missed, 2 dropped: stale 2)"), row
    assert summarize([]).ground_intake == {}
    assert dict(summary_rows(summarize([])))["taken in by the ground"] == "-"


def test_a_large_swarms_summary_is_said_in_sums_and_exceptions() -> None:
    """Above the live view's row-per-UAV size, the summary's UAV lists become a count and
    ranges, the landing a count with the UAVs that did not; a small swarm keeps its lists.
    The sensors come from the flown plan (write_flight's: two cameras)."""
    ids = [u for u in range(49) if u != 12]
    s = MissionSummary(uavs=ids, landed_disarmed={u: u not in (3, 17) for u in ids},
                       left_formation=[f"t+{k}.0 s UAV {k} left" for k in range(8)])
    rows = dict(summary_rows(s))
    assert rows["UAVs flown"] == "48: 0-11, 13-48"
    assert rows["landed and disarmed"] == "46 of 48; NO: 3, 17"
    assert rows["left the formation"] == (
        "t+0.0 s UAV 0 left; t+1.0 s UAV 1 left; t+2.0 s UAV 2 left; t+3.0 s UAV 3 left; "
        "t+4.0 s UAV 4 left; and 3 more (summary.json)")
    s.landed_disarmed = dict.fromkeys(ids, True)
    assert dict(summary_rows(s))["landed and disarmed"] == "all 48"
    small = MissionSummary(uavs=[0, 1, 2], landed_disarmed={0: True, 1: False, 2: True},
                           left_formation=[f"t+{k}.0 s UAV {k} left" for k in range(8)])
    rows = dict(summary_rows(small))
    assert rows["UAVs flown"] == "0, 1, 2"
    assert rows["landed and disarmed"] == "0: yes, 1: NO, 2: yes"
    assert rows["left the formation"].count("left") == 8
    assert id_ranges([5, 1, 2, 3, 7, 9, 10]) == "1-3, 5, 7, 9-10"
    assert id_ranges([]) == ""


def test_the_summary_knows_each_uavs_sensor_from_the_plan(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    write_flight(path)
    assert summarize(read_log(path)).sensors == {1: "camera", 2: "camera"}


def test_the_loops_rate_is_said_per_phase_and_weighs_time_not_intervals() -> None:
    """Three UAVs at 50 Hz through the formation, at 12.5 Hz while tracking (one state in
    four), 50 Hz again while landing, with a re-plan's second formation stretch: the rate per
    phase is each stretch's states over its time. The tracking took 30 s of the 65 with
    every interval late, yet it sent few intervals: 18 % of them are late."""
    f = Flight()
    f.phases = [(-1.0, "takeoff", ""), (0.0, "formation", ""), (10.0, "track", ""),
                (30.0, "formation", "re-plan"), (35.0, "track", ""), (45.0, "land", ""),
                (65.0, "done", "")]
    f.t_end = 65.0
    slow = [(10.0, 30.0), (35.0, 45.0)]
    for uav in (1, 2, 3):
        stamps = [k * 0.02 for k in range(int(65.0 / 0.02))]
        kept = [t for k, t in enumerate(stamps)
                if not any(a <= t < b for a, b in slow) or k % 4 == 0]
        f.states[uav] = [(t, np.zeros(3), np.zeros(3)) for t in kept]
    late = np.concatenate(list(state_intervals(f).values()))
    assert late_intervals(late).mean() == pytest.approx(375 / 2125, abs=0.01)
    rates = loop_rates(f)
    assert rates == pytest.approx({"formation": 50.0, "track": 12.5, "land": 50.0}, abs=0.2)
    s = MissionSummary(loop_rate_hz=rates)
    assert dict(summary_rows(s))["states a second per UAV (the loops' rate, 50 Hz)"] == (
        "formation 50.0, tracking 12.5, landing 50.0")
