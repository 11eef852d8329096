"""Commands and setpoints as the mock answers them, without sockets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock import Flavour, MockSettings, Mode, Vehicle
from sim_bridge.mock.commands import CommandHandler, setpoint_from_message
from sim_bridge.mock.enums import MavCmd, MavFrame, MavResult, MsgId
from sim_bridge.mock.messages import Drop
from sim_bridge.mock.telemetry import Schedule

NAN = math.nan
VEL_MASK = 0b0000_1001_1100_0111


def handler(flavour: Flavour = Flavour.PX4) -> CommandHandler:
    s = MockSettings(flavour=flavour)
    v = Vehicle(s, s.home, np.random.default_rng(0))
    return CommandHandler(v, Schedule(s.telemetry), lambda: (s.home.lat, s.home.lon, s.home.alt))


def long(cmd: int, *p: float, target: int = 1, comp: int = 1) -> object:
    params = [*p, *([0.0] * (7 - len(p)))]
    msg = mavlink.MAVLink_command_long_message(target, comp, cmd, 0, *params)
    msg._header = mavlink.MAVLink_header(76, srcSystem=245, srcComponent=190)
    return msg


def result(h: CommandHandler, msg: object) -> int:
    out = h.handle(msg)
    ack = out.replies[-1]
    assert ack.get_msgId() == MsgId.COMMAND_ACK and ack.target_system == 245
    return int(ack.result)


def test_arm_force_magic_and_bad_params() -> None:
    h = handler()
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 2.0)) == MavResult.DENIED
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, NAN)) == MavResult.DENIED
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 1)) == MavResult.ACCEPTED
    h.vehicle.takeoff(3.0)
    for _ in range(100):
        h.vehicle.step(0.02)
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 0)) == MavResult.TEMPORARILY_REJECTED
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 0, 21196)) == MavResult.ACCEPTED
    assert not h.vehicle.armed


@pytest.mark.parametrize(
    ("main", "sub", "expected", "mode"),
    [
        (4, 3, MavResult.ACCEPTED, Mode.HOLD),
        (4, 6, MavResult.ACCEPTED, Mode.LAND),
        (4, 5, MavResult.ACCEPTED, Mode.RTL),
        (3, 0, MavResult.TEMPORARILY_REJECTED, Mode.HOLD),  # POSCTL: needs an RC pilot
        (4, 4, MavResult.TEMPORARILY_REJECTED, Mode.HOLD),  # MISSION: there is none
        (6, 0, MavResult.TEMPORARILY_REJECTED, Mode.HOLD),  # OFFBOARD without a stream
        (42, 0, MavResult.DENIED, Mode.HOLD),
    ],
)
def test_px4_do_set_mode(main: int, sub: int, expected: int, mode: Mode) -> None:
    h = handler()
    assert result(h, long(MavCmd.DO_SET_MODE, 1, main, sub)) == expected
    assert h.vehicle.mode is mode


def test_ardupilot_do_set_mode_and_takeoff_relative_altitude() -> None:
    h = handler(Flavour.ARDUPILOT)
    assert result(h, long(MavCmd.DO_SET_MODE, 1, 3)) == MavResult.FAILED  # AUTO: no mission
    assert result(h, long(MavCmd.DO_SET_MODE, 1, 4)) == MavResult.ACCEPTED
    assert h.vehicle.mode_name == "GUIDED"
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 1)) == MavResult.ACCEPTED
    assert result(h, long(MavCmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 7.0)) == MavResult.ACCEPTED
    for _ in range(600):
        h.vehicle.step(0.02)
    assert h.vehicle.position[2] == pytest.approx(-7.0, abs=0.05)


def test_px4_takeoff_altitude_is_amsl() -> None:
    h = handler()
    home_alt = h.vehicle.home.alt
    result(h, long(MavCmd.COMPONENT_ARM_DISARM, 1))
    assert result(h, long(MavCmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, home_alt + 4.0)) == 0
    for _ in range(600):
        h.vehicle.step(0.02)
    assert h.vehicle.position[2] == pytest.approx(-4.0, abs=0.05)


def test_request_message_and_intervals() -> None:
    h = handler()
    out = h.handle(long(MavCmd.REQUEST_MESSAGE, MsgId.AUTOPILOT_VERSION))
    assert [m.get_msgId() for m in out.replies] == [MsgId.AUTOPILOT_VERSION, MsgId.COMMAND_ACK]
    assert result(h, long(MavCmd.REQUEST_MESSAGE, 9999)) == MavResult.DENIED
    assert result(h, long(MavCmd.SET_MESSAGE_INTERVAL, MsgId.ATTITUDE, 100_000)) == 0
    out = h.handle(long(MavCmd.GET_MESSAGE_INTERVAL, MsgId.ATTITUDE))
    assert out.replies[0].interval_us == 100_000
    assert result(h, long(MavCmd.SET_MESSAGE_INTERVAL, MsgId.HEARTBEAT, 10)) == MavResult.DENIED
    assert result(h, long(31000)) == MavResult.UNSUPPORTED


def test_commands_for_another_vehicle_are_ignored() -> None:
    h = handler()
    out = h.handle(long(MavCmd.COMPONENT_ARM_DISARM, 1, target=2))
    assert out.replies == [] and out.dropped is Drop.NOT_FOR_US
    assert not h.vehicle.armed
    assert result(h, long(MavCmd.COMPONENT_ARM_DISARM, 1, target=0)) == MavResult.ACCEPTED


def _sp(mask: int, frame: int = MavFrame.LOCAL_NED, **values: float) -> object:
    f = {k: values.get(k, NAN) for k in ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz")}
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *f.values(), values.get("yaw", NAN), values.get("yaw_rate", NAN)
    )


def test_type_mask_is_honoured_and_ignored_fields_may_be_nan() -> None:
    sp = setpoint_from_message(_sp(VEL_MASK, vx=1.0, vy=2.0, vz=-0.5, yaw=0.3))
    assert not isinstance(sp, Drop)
    np.testing.assert_array_equal(sp.velocity, [1.0, 2.0, -0.5])
    assert np.all(np.isnan(sp.position)) and sp.yaw == 0.3 and sp.yaw_rate is None


@pytest.mark.parametrize(
    ("msg", "drop"),
    [
        (_sp(VEL_MASK, vx=NAN, vy=0.0, vz=0.0, yaw=0.0), Drop.BAD_VALUE),
        (_sp(VEL_MASK, vx=math.inf, vy=0.0, vz=0.0, yaw=0.0), Drop.BAD_VALUE),
        (_sp(VEL_MASK, vx=1e3, vy=0.0, vz=0.0, yaw=0.0), Drop.BAD_VALUE),
        (_sp(VEL_MASK, vx=1.0, vy=0.0, vz=0.0, yaw=NAN), Drop.BAD_VALUE),
        (_sp(0b0000_1111_1111_1111), Drop.UNSUPPORTED),  # nothing to fly
        (_sp(0b0000_1111_0011_1111, afx=1.0, afy=0.0), Drop.UNSUPPORTED),  # acceleration only
        (_sp(VEL_MASK, MavFrame.LOCAL_OFFSET_NED, vx=1, vy=0, vz=0, yaw=0), Drop.UNSUPPORTED),
        (_sp(0b0000_1101_1111_1000, MavFrame.BODY_NED, x=1, y=0, z=0, yaw=0), Drop.UNSUPPORTED),
    ],
)
def test_bad_setpoints_are_dropped(msg: object, drop: Drop) -> None:
    h = handler()
    out = h.handle(msg)
    assert out.dropped is drop
    assert h.vehicle.setpoint_age() == math.inf  # nothing reached the vehicle


_ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, 1.0, 21196.0, 2.0**32, -1.0, 4.0, 6.0]),
)


@settings(max_examples=400, deadline=None)
@given(
    cmd=st.sampled_from([*list(MavCmd), 0, 65535]),
    params=st.lists(_ANY_FLOAT, min_size=7, max_size=7),
    flavour=st.sampled_from(list(Flavour)),
)
def test_any_command_parameters_get_an_answer_and_never_raise(
    cmd: int, params: list[float], flavour: Flavour
) -> None:
    h = handler(flavour)
    out = h.handle(long(cmd, *params))
    assert int(out.replies[-1].result) in {int(r) for r in MavResult}
    h.vehicle.step(0.02)
    assert np.all(np.isfinite(h.vehicle.position))


@settings(max_examples=300, deadline=None)
@given(
    mask=st.integers(0, 0xFFFF),
    frame=st.integers(0, 25),
    values=st.lists(_ANY_FLOAT, min_size=11, max_size=11),
)
def test_any_setpoint_is_either_refused_or_flyable(
    mask: int, frame: int, values: list[float]
) -> None:
    msg = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *values)
    sp = setpoint_from_message(msg)
    if isinstance(sp, Drop):
        return
    h = handler()
    h.vehicle.setpoint(sp)
    h.vehicle.arm()
    assert h.vehicle.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED
    for _ in range(50):
        h.vehicle.step(0.02)
    v = h.vehicle
    assert np.all(np.isfinite(v.position)) and math.isfinite(v.yaw)
    assert np.linalg.norm(v.velocity) <= v._limits.v_max + 1e-9


def test_ardupilot_offset_and_body_frames() -> None:
    h = handler(Flavour.ARDUPILOT)
    v = h.vehicle
    v.set_mode(Mode.GUIDED)
    v.arm()
    v.takeoff(5.0)
    for _ in range(400):
        v.step(0.02)
    v.yaw = math.pi / 2  # facing east
    start = v.position.copy()
    # BODY_OFFSET_NED: 10 m forward of the vehicle = 10 m east
    pos_mask = 0b0000_1101_1111_1000
    assert h.handle(_sp(pos_mask, MavFrame.BODY_OFFSET_NED, x=10.0, y=0.0, z=0.0)).dropped is None
    assert v._guided_target is not None
    np.testing.assert_allclose(
        v._guided_target.position, start + np.array([0.0, 10.0, 0.0]), atol=1e-9
    )
    # LOCAL_OFFSET_NED: 3 m north of the vehicle, NED axes
    assert h.handle(_sp(pos_mask, MavFrame.LOCAL_OFFSET_NED, x=3.0, y=0.0, z=0.0)).dropped is None
    assert v._guided_target is not None
    np.testing.assert_allclose(
        v._guided_target.position, start + np.array([3.0, 0.0, 0.0]), atol=1e-9
    )
    # BODY_NED velocity forward = east; the unused vertical stays unused
    mask = VEL_MASK | 0b100000 | 0b0100_0000_0000  # also ignore vz and yaw
    assert h.handle(_sp(mask, MavFrame.BODY_NED, vx=2.0, vy=0.0)).dropped is None
    assert v._guided_target is not None
    target = v._guided_target.velocity
    np.testing.assert_allclose(target[:2], [0.0, 2.0], atol=1e-9)
    assert math.isnan(target[2])
    # PX4 refuses offsets
    assert (
        handler().handle(_sp(pos_mask, MavFrame.LOCAL_OFFSET_NED, x=1, y=0, z=0)).dropped
        is Drop.UNSUPPORTED
    )


def test_ping_and_timesync_requests_are_answered() -> None:
    h = handler()
    for _ in range(50):
        h.vehicle.step(0.02)
    ping = mavlink.MAVLink_ping_message(123, 7, 0, 0)
    ping._header = mavlink.MAVLink_header(4, srcSystem=245, srcComponent=190)
    (pong,) = h.handle(ping).replies
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (
        123,
        7,
        245,
        190,
    )
    (sync,) = h.handle(mavlink.MAVLink_timesync_message(0, 555)).replies
    assert sync.ts1 == 555 and sync.tc1 == pytest.approx(1e9, rel=1e-6)  # 1 s after boot
    assert h.handle(mavlink.MAVLink_timesync_message(9, 555)).replies == []  # an answer


@settings(max_examples=400, deadline=None)
@given(
    mask=st.integers(0, 0xFFFF),
    frame=st.sampled_from([MavFrame.LOCAL_NED, MavFrame.BODY_NED, MavFrame.LOCAL_OFFSET_NED,
                           MavFrame.BODY_OFFSET_NED, 0, 3]),
    values=st.lists(_ANY_FLOAT, min_size=11, max_size=11),
    flavour=st.sampled_from([Flavour.PX4, Flavour.ARDUPILOT]),
)
def test_a_setpoint_is_refused_exactly_by_its_rules(
    mask: int, frame: int, values: list[float], flavour: Flavour
) -> None:
    # the rules of setpoint_from_message's docstring, written out once more, field by field
    msg = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *values)
    f = [float(getattr(msg, k)) for k in ("x", "y", "z", "vx", "vy", "vz", "yaw", "yaw_rate")]
    used = [not mask & (1 << bit) for bit in (0, 1, 2, 3, 4, 5, 10, 11)]
    p_used, v_used = any(used[:3]), any(used[3:6])
    body = frame in (MavFrame.BODY_NED, MavFrame.BODY_OFFSET_NED)
    limits = [100_000.0] * 3 + [100.0] * 3 + [math.inf, 100.0]
    if flavour is Flavour.PX4:
        frame_ok = frame in (MavFrame.LOCAL_NED, MavFrame.BODY_NED) and not (body and p_used)
    else:
        frame_ok = frame in (MavFrame.LOCAL_NED, MavFrame.LOCAL_OFFSET_NED, MavFrame.BODY_NED,
                             MavFrame.BODY_OFFSET_NED)
    if not (p_used or v_used) or not frame_ok:
        expected: Drop | None = Drop.UNSUPPORTED
    elif any(u and not (math.isfinite(x) and abs(x) <= lim)
             for u, x, lim in zip(used, f, limits, strict=True)):
        expected = Drop.BAD_VALUE
    else:
        expected = None
    sp = setpoint_from_message(msg, flavour)
    if expected is not None:
        assert sp is expected
        return
    assert not isinstance(sp, Drop)
    for axis, (u, x) in enumerate(zip(used[:6], f[:6], strict=True)):
        got = (sp.position if axis < 3 else sp.velocity)[axis % 3]
        assert (got == x) if u else math.isnan(got)
    assert sp.yaw == (f[6] if used[6] else None)
    assert sp.yaw_rate == (f[7] if used[7] else None)
