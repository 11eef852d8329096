"""The parameter protocol: list, read, set (validated), and the vehicle flies the new value."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock import Flavour, MockSettings, Mode, Setpoint, Vehicle
from sim_bridge.mock.commands import CommandHandler
from sim_bridge.mock.enums import MavResult
from sim_bridge.mock.messages import Codec, parse_frames
from sim_bridge.mock.telemetry import Schedule


def handler(flavour: Flavour = Flavour.PX4) -> CommandHandler:
    s = MockSettings(flavour=flavour)
    v = Vehicle(s, s.home, np.random.default_rng(0), sysid=3)
    return CommandHandler(v, Schedule(s.telemetry), lambda: (s.home.lat, s.home.lon, s.home.alt))


def _values(out: object) -> dict[str, tuple[float, int]]:
    replies = out.replies  # type: ignore[attr-defined]
    return {m.param_id: (m.param_value, m.param_type) for m in replies}


def test_list_read_and_px4_bytewise_integers() -> None:
    h = handler()
    out = h.handle(mavlink.MAVLink_param_request_list_message(3, 1))
    values = _values(out)
    assert values["COM_OF_LOSS_T"] == (pytest.approx(1.0), 9)
    assert {m.param_count for m in out.replies} == {len(out.replies)}
    assert sorted(m.param_index for m in out.replies) == list(range(len(out.replies)))
    raw, kind = values["MAV_SYS_ID"]
    assert kind == 6 and struct.unpack("<i", struct.pack("<f", raw))[0] == 3  # bytewise int
    read = h.handle(mavlink.MAVLink_param_request_read_message(3, 1, b"MIS_TAKEOFF_ALT", -1))
    assert _values(read)["MIS_TAKEOFF_ALT"][0] == pytest.approx(2.5)
    assert h.handle(mavlink.MAVLink_param_request_read_message(3, 1, b"NO_SUCH", -1)).replies == []


def test_set_changes_the_flight_and_refuses_out_of_range_values() -> None:
    h = handler()
    v = h.vehicle
    out = h.handle(mavlink.MAVLink_param_set_message(3, 1, b"COM_OF_LOSS_T", 0.4, 9))
    assert _values(out)["COM_OF_LOSS_T"][0] == pytest.approx(0.4)
    out = h.handle(mavlink.MAVLink_param_set_message(3, 1, b"COM_OF_LOSS_T", -2.0, 9))
    assert _values(out)["COM_OF_LOSS_T"][0] == pytest.approx(0.4)  # refused: the old value
    assert v.events[-1].what == "param refused"
    # the new timeout is what the vehicle now flies
    v.arm()
    v.takeoff(3.0)
    for _ in range(300):
        v.step(0.02)
    v.setpoint(Setpoint(position=np.full(3, np.nan), velocity=np.zeros(3)))
    assert v.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED
    for _ in range(21):  # 0.42 s
        v.step(0.02)
    assert v.mode is Mode.HOLD
    # an integer parameter, bytewise as PX4 encodes it: COM_OBL_RC_ACT 4 = Land
    land = struct.unpack("<f", struct.pack("<i", 4))[0]
    h.handle(mavlink.MAVLink_param_set_message(3, 1, b"COM_OBL_RC_ACT", land, 6))
    assert v.flight.offboard_loss_action == "land"


def test_ardupilot_parameters_in_centimetres() -> None:
    h = handler(Flavour.ARDUPILOT)
    values = _values(h.handle(mavlink.MAVLink_param_request_list_message(3, 1)))
    assert values["WPNAV_SPEED"][0] == pytest.approx(500.0)
    assert values["SYSID_THISMAV"] == (3.0, 6)  # cast, not bytewise
    h.handle(mavlink.MAVLink_param_set_message(3, 1, b"WPNAV_SPEED", 250.0, 9))
    assert h.vehicle.flight.cruise_speed == pytest.approx(2.5)


def test_param_value_frames_round_trip() -> None:
    h = handler()
    out = h.handle(mavlink.MAVLink_param_request_list_message(3, 1))
    codec = Codec(3)
    data = b"".join(codec.pack(m) for m in out.replies)
    frames, drops = parse_frames(data)
    assert len(frames) == len(out.replies) and not drops
    names = [Codec(3).decode(f).param_id for f in frames]
    assert names == [m.param_id for m in out.replies]
