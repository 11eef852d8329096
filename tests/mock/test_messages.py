"""Framing and telemetry, tested from bytes (and against pymavlink's own encoder)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock import MockSettings, Vehicle
from sim_bridge.mock.messages import BUILDERS, Codec, Drop, build_global_position_int, parse_frames
from sim_bridge.mock.modes import px4_custom_mode

# HEARTBEAT from system 1, component 1, seq 0: type 2 (quadrotor), autopilot 12 (PX4),
# base_mode 0x1d, custom_mode 0x03040000 (AUTO.LOITER), status 3, mavlink_version 3.
# Written out from the MAVLink 2 layout; the CRC is checked below by a plain X.25 oracle.
HEARTBEAT_BYTES = bytes.fromhex("fd09000000010100000000000403020c1d0303" + "2dc7")


def _x25(data: bytes) -> int:
    """CRC-16/MCRF4XX, bit by bit: the oracle for the framing's CRC."""
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _pymavlink_frame(msg: object, sysid: int = 1) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    raw: bytes = msg.pack(mav)  # type: ignore[attr-defined]
    return raw


def test_heartbeat_literal_parses() -> None:
    crc_extra = 50  # HEARTBEAT's CRC_EXTRA in common.xml
    assert _x25(HEARTBEAT_BYTES[1:-2] + bytes([crc_extra])) == int.from_bytes(
        HEARTBEAT_BYTES[-2:], "little"
    )
    ref = _pymavlink_frame(
        mavlink.MAVLink_heartbeat_message(2, 12, 0x1D, px4_custom_mode(4, 3), 3, 3)
    )
    assert ref == HEARTBEAT_BYTES
    frames, drops = parse_frames(HEARTBEAT_BYTES)
    assert not drops
    (frame,) = frames
    assert (frame.version, frame.msgid, frame.sysid, frame.compid, frame.seq) == (2, 0, 1, 1, 0)
    msg = Codec(1).decode(frame)
    assert msg.custom_mode == 0x03040000 and msg.autopilot == 12


def test_two_frames_in_one_datagram_with_junk_between() -> None:
    a = _pymavlink_frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    b = _pymavlink_frame(mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0), sysid=7)
    frames, drops = parse_frames(b"\x00\x01\x02" + a + b"junk" + b)
    assert [f.msgid for f in frames] == [0, 30]
    assert frames[1].sysid == 7
    assert drops == {Drop.JUNK: 7}


def test_bad_crc_truncation_flags_and_unknown_ids_are_counted() -> None:
    good = _pymavlink_frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    assert parse_frames(bytes(bad_crc))[1][Drop.BAD_CRC] == 1
    assert parse_frames(good[:-3])[1][Drop.TRUNCATED] >= 1
    flags = bytearray(good)
    flags[2] = 0x80
    assert parse_frames(bytes(flags))[1][Drop.BAD_FLAGS] == 1
    unknown = bytearray(good)
    unknown[7:10] = (0xFFFFFF - 3).to_bytes(3, "little")
    frames, drops = parse_frames(bytes(unknown) + good)
    assert drops == {Drop.UNKNOWN_ID: 1}
    assert len(frames) == 1  # the good frame after the unknown one survives


def test_mavlink1_frames_are_understood() -> None:
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    raw = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav, force_mavlink1=True)
    (frame,), drops = parse_frames(raw)
    assert frame.version == 1 and frame.sysid == 3 and not drops
    assert Codec(1).decode(frame).type == 6


def test_codec_numbers_its_frames() -> None:
    codec = Codec(9)
    seqs = [
        parse_frames(codec.pack(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)))[0][0].seq
        for _ in range(300)
    ]
    assert seqs[:3] == [0, 1, 2] and seqs[256] == 0


def test_global_position_int_uses_px4_units() -> None:
    s = MockSettings()
    v = Vehicle(s, s.home, np.random.default_rng(0))
    v.velocity = np.array([1.234, -0.5, 0.25])
    v.yaw = math.radians(-90.0)
    msg = build_global_position_int(v, (47.1234567, 8.7654321, 490.5))
    raw = Codec(1).pack(msg)
    back = Codec(1).decode(parse_frames(raw)[0][0])
    assert (back.lat, back.lon, back.alt) == (471234567, 87654321, 490500)
    assert back.relative_alt == round((490.5 - s.home.alt) * 1000)
    assert (back.vx, back.vy, back.vz) == (123, -50, 25)
    assert back.hdg == 27000


@pytest.mark.parametrize("msgid", sorted(BUILDERS))
def test_every_builder_packs_and_parses_back(msgid: int) -> None:
    s = MockSettings()
    v = Vehicle(s, s.home, np.random.default_rng(0))
    msg = BUILDERS[msgid](v, (s.home.lat, s.home.lon, s.home.alt))
    (frame,), drops = parse_frames(Codec(1).pack(msg))
    assert frame.msgid == msgid and not drops
    assert Codec(1).decode(frame).get_msgId() == msgid


@pytest.mark.parametrize("msgid", sorted(BUILDERS))
def test_codec_packs_the_same_bytes_as_pymavlink(msgid: int) -> None:
    s = MockSettings()
    v = Vehicle(s, s.home, np.random.default_rng(0))
    v.position = np.array([12.5, -3.25, -7.0])
    v.velocity = np.array([1.5, 0.0, -0.25])
    v.yaw = 0.7
    geo = (47.1, 8.2, 495.0)
    codec = Codec(5)
    mav = mavlink.MAVLink(None, srcSystem=5, srcComponent=1)
    for seq in range(3):  # also checks that both number their frames alike
        ours = codec.pack(BUILDERS[msgid](v, geo))
        theirs = BUILDERS[msgid](v, geo).pack(mav)
        mav.seq += 1
        assert ours == theirs, seq


@pytest.mark.parametrize("msg", [
    mavlink.MAVLink_heartbeat_message(2, 12, 0x1D, px4_custom_mode(4, 3), 3, 3),
    mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # all zero: one byte
    mavlink.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.0, 0.0, 0.0),  # zeros trimmed
    mavlink.MAVLink_global_position_int_message(5, 473977420, 85455940, 488000, 5000,
                                                 -12, 7, 0, 9000),
])
def test_the_codecs_frames_are_pymavlinks_byte_for_byte(msg: object) -> None:
    for seq in (0, 1, 255):
        ours = Codec(7)
        ours._mav.seq = seq
        ref = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        ref.seq = seq
        assert ours.pack(msg) == msg.pack(ref)  # type: ignore[attr-defined]
