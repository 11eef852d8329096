"""The small pure parts: mode numbers, MAVLink constants, the stream schedule, link faults."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock import enums
from sim_bridge.mock.enums import MavResult, MsgId
from sim_bridge.mock.faults import LinkFaults
from sim_bridge.mock.modes import (
    ARDUPILOT_RULES,
    PX4_RULES,
    Mode,
    ModeFlag,
    ModeRequestProblem,
    px4_custom_mode,
    px4_split_custom_mode,
)
from sim_bridge.mock.settings import FaultSettings, TelemetrySettings
from sim_bridge.mock.telemetry import Schedule

_PREFIX = {
    enums.MavResult: "MAV_RESULT_",
    enums.MavCmd: "MAV_CMD_",
    enums.MavFrame: "MAV_FRAME_",
    enums.TypeMask: "POSITION_TARGET_TYPEMASK_",
    enums.MavState: "MAV_STATE_",
    enums.MavType: "MAV_TYPE_",
    enums.MavProtocolCapability: "MAV_PROTOCOL_CAPABILITY_",
    enums.MavBatteryFunction: "MAV_BATTERY_FUNCTION_",
    enums.MavBatteryType: "MAV_BATTERY_TYPE_",
    ModeFlag: "MAV_MODE_FLAG_",
}
_RENAMED = {"GYRO_3D": "3D_GYRO", "ACCEL_3D": "3D_ACCEL", "MAG_3D": "3D_MAG"}
_NO_SENSOR_PREFIX = {"PREARM_CHECK", "AHRS"}


@pytest.mark.parametrize("enum", [*_PREFIX, enums.SysStatusSensor, enums.MsgId])
def test_constants_match_pymavlink(enum: type) -> None:
    for member in enum:  # type: ignore[attr-defined]
        if enum is enums.SysStatusSensor:
            name = "MAV_SYS_STATUS_" + ("" if member.name in _NO_SENSOR_PREFIX else "SENSOR_")
            name += _RENAMED.get(member.name, member.name)
            assert getattr(mavlink, name) == member.value, name
        elif enum is enums.MsgId:
            assert getattr(mavlink, f"MAVLINK_MSG_ID_{member.name}") == member.value
        else:
            assert getattr(mavlink, _PREFIX[enum] + member.name) == member.value, member
    assert mavlink.GPS_FIX_TYPE_3D_FIX == enums.GpsFixType.FIX_3D


def test_px4_custom_mode_packing() -> None:
    # OFFBOARD is main 6, sub 0 -> 0x00060000; AUTO.LOITER main 4 sub 3 -> 0x03040000
    assert PX4_RULES.custom_mode(Mode.OFFBOARD) == 0x00060000 == px4_custom_mode(6)
    assert PX4_RULES.custom_mode(Mode.HOLD) == 0x03040000
    assert px4_split_custom_mode(0x05040000) == (4, 5)
    for mode in PX4_RULES.modes:
        main, sub = px4_split_custom_mode(PX4_RULES.custom_mode(mode))
        assert PX4_RULES.requested_mode(1, main, sub) is mode
    assert PX4_RULES.requested_mode(0, 4, 3) is ModeRequestProblem.NOT_AVAILABLE


def test_ardupilot_modes_and_names() -> None:
    assert ARDUPILOT_RULES.custom_mode(Mode.GUIDED) == 4
    assert ARDUPILOT_RULES.requested_mode(1, 6, 0) is Mode.RTL
    assert ARDUPILOT_RULES.requested_mode(1, 99, 0) is ModeRequestProblem.UNKNOWN
    assert ARDUPILOT_RULES.requested_mode(1, 13, 0) is ModeRequestProblem.NOT_AVAILABLE
    assert ARDUPILOT_RULES.mode_name(Mode.HOLD) == "LOITER"
    assert PX4_RULES.mode_name(Mode.HOLD) == "AUTO.LOITER"
    armed = ARDUPILOT_RULES.base_mode(Mode.GUIDED, armed=True)
    assert armed & ModeFlag.SAFETY_ARMED and armed & ModeFlag.CUSTOM_MODE_ENABLED


def test_schedule_rates_and_message_interval() -> None:
    s = Schedule(TelemetrySettings(), now=0.0)
    counts: dict[int, int] = {}
    for k in range(500):  # 10 s at 50 Hz
        for m in s.due(k * 0.02):
            counts[m] = counts.get(m, 0) + 1
    assert counts[MsgId.LOCAL_POSITION_NED] == 500
    assert counts[MsgId.HEARTBEAT] == 10
    assert counts[MsgId.GPS_RAW_INT] == 50
    assert s.set_interval(MsgId.LOCAL_POSITION_NED, -1, 10.0) == MavResult.ACCEPTED
    assert MsgId.LOCAL_POSITION_NED not in s.due(10.0)
    assert s.interval_us(MsgId.LOCAL_POSITION_NED) == -1
    assert s.set_interval(MsgId.LOCAL_POSITION_NED, 0, 10.0) == MavResult.ACCEPTED
    assert s.interval_us(MsgId.LOCAL_POSITION_NED) == 20_000


def test_schedule_skips_ahead_instead_of_bursting() -> None:
    s = Schedule(TelemetrySettings(), now=0.0)
    s.due(0.0)
    assert s.due(5.0).count(MsgId.ATTITUDE) == 1
    assert MsgId.ATTITUDE not in s.due(5.01)


def test_loss_is_seeded_and_near_its_probability() -> None:
    def lost(seed: int) -> list[bool]:
        f = LinkFaults(FaultSettings(loss=0.2), np.random.default_rng(seed))
        out = []
        for k in range(5000):
            f.offer(k * 0.02, b"x", ("127.0.0.1", 1))
            out.append(not f.release(k * 0.02))
        return out

    a = lost(1)
    assert a == lost(1)
    assert np.mean(a) == pytest.approx(0.2, abs=0.02)  # 5000 trials: s.e. 0.006


def test_delay_keeps_order_and_cut_drops_for_its_duration() -> None:
    f = LinkFaults(FaultSettings(delay_s=0.1), np.random.default_rng(0))
    for k in range(5):
        f.offer(k * 0.01, bytes([k]), ("h", 1))
    assert f.release(0.09) == []
    assert [d for d, _ in f.release(0.2)] == [bytes([k]) for k in range(5)]
    f.configure(delay_s=0.0)
    f.cut(now=1.0, seconds=2.0)
    f.offer(2.9, b"a", ("h", 1))
    f.offer(3.0, b"b", ("h", 1))
    assert [d for d, _ in f.release(3.0)] == [b"b"]
    assert f.counters.cut == 1
    with pytest.raises(ValueError, match="probability"):
        f.configure(loss=1.5)


def test_corruption_flips_exactly_one_bit() -> None:
    f = LinkFaults(FaultSettings(corrupt=1.0), np.random.default_rng(0))
    data = bytes(range(64))
    f.offer(0.0, data, ("h", 1))
    ((out, _),) = f.release(0.0)
    diff = [a ^ b for a, b in zip(data, out, strict=True) if a != b]
    assert len(diff) == 1 and bin(diff[0]).count("1") == 1


def test_public_face() -> None:
    import sim_bridge.mock as mock

    assert sorted(mock.__all__) == [
        "Flavour",
        "FleetCrashed",
        "FleetStateError",
        "Home",
        "LandedState",
        "LinkControl",
        "LossAction",
        "MockError",
        "MockFleet",
        "MockSettings",
        "Mode",
        "Setpoint",
        "Vehicle",
        "VehicleTruth",
        "free_port_block",
    ]
    for name in mock.__all__:
        assert getattr(mock, name) is not None
    assert issubclass(mock.MockError, __import__("infoswarm.errors").errors.InfoswarmError)
