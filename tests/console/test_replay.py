"""A mission log played back: the frame at t is what the ground service knew at t."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from gcs.console.replay import MissionReplay
from gcs.console.settings import ConsoleSettings
from gcs.missionlog import LogKind, MissionLog
from gcs.planning import PlanSettings, plan_formation
from protocol.messages import (
    Ack,
    AckResult,
    Command,
    CommandKind,
    GeodeticOrigin,
    Lifecycle,
    PlanMessage,
    TargetEstimate,
    UavState,
    UavStatus,
)

T0 = 1_800_000_000.0


def write_log(path: Path) -> None:
    plan = plan_formation(PlanSettings(target_enu_m=(10.0, 20.0, 8.0)), created_unix=T0).plan
    plan = plan.model_copy(update={"slots": tuple(
        s.model_copy(update={"uav_id": s.index}) for s in plan.slots)})
    with MissionLog(path) as log:
        log.write(T0, LogKind.EVENT, {"phase": "connect", "reason": "mission started"})
        log.write(T0 + 1, LogKind.PLAN, PlanMessage(
            plan=plan, origin=GeodeticOrigin(lat_deg=47.1, lon_deg=8.2, alt_m=500.0)))
        log.write(T0 + 2, LogKind.EVENT, {"phase": "arm", "reason": "plan published"})
        for k in range(200):  # 20 s of states at 10 Hz, UAV 0 flying east at 1 m/s
            t = T0 + k * 0.1
            log.write(t, LogKind.STATE, UavState(uav_id=0, position=(k * 0.1, 0.0, 10.0),
                                                 velocity=(1.0, 0.0, 0.0), yaw=0.0, stamp=t))
            if k % 10 == 0:
                log.write(t, LogKind.STATUS, UavStatus(
                    uav_id=0, lifecycle=Lifecycle.IN_FORMATION if k >= 100
                    else Lifecycle.TAKING_OFF, mode="offboard", armed=True, link_age_s=0.1))
                log.write(t, LogKind.TARGET, TargetEstimate(
                    position=(10.0, 20.0, 8.0), velocity=(0.0, 0.0, 0.0),
                    position_sigma=(0.2, 0.1, 0.05), stamp=t))
                log.write(t, LogKind.TRUTH, TargetEstimate(
                    position=(10.1, 20.0, 8.0), velocity=(0.0, 0.0, 0.0), stamp=t))
        cmd = Command(command_id="c1", kind=CommandKind.HOLD)
        log.write(T0 + 12, LogKind.COMMAND, {**cmd.model_dump(mode="json"), "sender": "operator"})
        log.write(T0 + 12.3, LogKind.ACK, Ack(command_id="c1", uav_id=0,
                                               result=AckResult.ACCEPTED))
        log.write(T0 + 12.4, LogKind.EVENT, {"phase": "hold", "reason": "operator"})
        log.write(T0 + 13, LogKind.NOTICE, {"phase": "hold", "reason": "something to know"})
        log.write(T0 + 14, LogKind.STATE, {"uav_id": 0, "position": "garbage"})
    with path.open("a") as fh:
        fh.write("{not json\n")


@pytest.fixture(scope="module")
def replay(tmp_path_factory: pytest.TempPathFactory) -> MissionReplay:
    path = tmp_path_factory.mktemp("replay") / "mission.jsonl"
    write_log(path)
    return MissionReplay(path, ConsoleSettings(trail_s=5.0))


def test_the_frame_at_t_is_the_last_known_state(replay: MissionReplay) -> None:
    f = replay.seek(T0 + 5.05)
    u = f["uavs"][0]
    assert u["p"][0] == pytest.approx(5.0)  # the state logged at T0 + 5.0, not the next
    assert u["lifecycle"] == "taking_off" and u["online"]
    assert f["phase"] == "arm"
    assert f["origin"]["lat_deg"] == 47.1
    assert f["target"]["cov_xy"] == [[pytest.approx(0.04), 0.0], [0.0, pytest.approx(0.01)]]
    assert f["truth"] == [10.1, 20.0, 8.0]
    assert f["plan"]["planned"]["logdet_f"] is not None
    assert u["loop"] == pytest.approx(10.0)  # its states a second, the 10 before T0 + 5.05
    assert replay.seek(T0 + 0.5)["uavs"][0]["loop"] is None  # not a second of them yet
    trail = f["trails"]["0"]
    assert trail[0][0] == pytest.approx(0.1) and trail[-1][0] == pytest.approx(5.0)  # 5 s


def test_later_the_phase_commands_answers_and_notices_follow(replay: MissionReplay) -> None:
    f = replay.seek(T0 + 13.5)
    assert f["phase"] == "hold"
    assert f["uavs"][0]["lifecycle"] == "in_formation"
    (c,) = f["commands"]
    assert c["action"] == "hold" and c["sender"] == "operator"
    assert c["results"] == {"0": {"result": "accepted", "reason": ""}}
    assert [n[2] for n in f["notices"]] == ["something to know"]
    before = replay.seek(T0 + 12.1)
    assert before["commands"][0]["results"] == {}  # the answer came later


def test_a_malformed_record_is_skipped_and_counted(replay: MissionReplay) -> None:
    assert replay.stats.malformed == 2  # the line that is not JSON, a state with no position
    f = replay.seek(T0 + 30)  # clamped to the last record: the garbage state is not shown
    assert f["t"] == pytest.approx(replay.t_last)
    assert f["uavs"][0]["p"][0] == pytest.approx(19.9)
    assert f["uavs"][0]["online"]  # its last status, at T0 + 19, is 0.9 s old there


def test_seeks_are_clamped_and_a_nan_goes_to_the_start(replay: MissionReplay) -> None:
    assert replay.seek(T0 - 100)["t"] == pytest.approx(replay.t_first)
    assert replay.seek(math.nan)["t"] == pytest.approx(replay.t_first)
    hello = replay.hello()
    assert hello[0]["type"] == "replay" and hello[0]["t_first"] == T0
    json.dumps(hello, allow_nan=False)


def test_a_missing_or_empty_log_is_refused_by_name(tmp_path: Path) -> None:
    from infoswarm.errors import SettingsError

    with pytest.raises(SettingsError, match="file not found"):
        MissionReplay(tmp_path / "nope.jsonl")
    (tmp_path / "empty.jsonl").write_text("")
    with pytest.raises(SettingsError, match="no records"):
        MissionReplay(tmp_path / "empty.jsonl")
