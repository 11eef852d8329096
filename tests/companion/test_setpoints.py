"""companion.link.setpoints: the setpoint frame is pymavlink's, byte for byte."""

from __future__ import annotations

import os
import random
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from companion.link.setpoints import send_setpoint


class _Wire:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


def _pair(signed: bool = False) -> tuple[Any, Any]:
    a, b = (mav.MAVLink(_Wire(), srcSystem=42, srcComponent=191) for _ in range(2))
    if signed:
        for m in (a, b):
            m.signing.secret_key = bytes(range(32))
            m.signing.sign_outgoing = True
            m.signing.timestamp = 10**9
    return a, b


def _values(rng: random.Random) -> tuple[Any, ...]:
    speed = rng.choice([0.0, -0.0, 1e-9, rng.uniform(-12.0, 12.0)])
    return (rng.randrange(2**32), rng.choice([0, 1, 7]), rng.choice([0, 1]),
            rng.choice([0, 1, 8]), rng.choice([2503, 0, 3527]), speed,
            rng.uniform(-5.0, 5.0), rng.choice([0.0, rng.uniform(-3.0, 3.0)]),
            rng.choice([0.0, rng.uniform(-3.2, 3.2)]))


def test_the_frames_sequence_and_counters_are_pymavlinks() -> None:
    rng = random.Random(11)
    ours, theirs = _pair()
    for _ in range(700):  # past a sequence number's wrap at 256
        boot, system, component, frame, mask, vn, ve, vd, yaw = _values(rng)
        send_setpoint(ours, boot, system, component, frame, mask, vn, ve, vd, yaw)
        theirs.set_position_target_local_ned_send(
            boot, system, component, frame, mask, 0.0, 0.0, 0.0, vn, ve, vd,
            0.0, 0.0, 0.0, yaw, 0.0)
    assert ours.file.frames == theirs.file.frames
    assert (ours.seq, ours.total_packets_sent, ours.total_bytes_sent) == (
        theirs.seq, theirs.total_packets_sent, theirs.total_bytes_sent)
    parsed = mav.MAVLink(None).decode(bytearray(ours.file.frames[-1]))
    assert parsed.get_type() == "SET_POSITION_TARGET_LOCAL_NED"


def test_a_signed_link_signs_through_pymavlink() -> None:
    ours, theirs = _pair(signed=True)
    send_setpoint(ours, 5, 1, 1, 1, 2503, 1.0, 2.0, -0.5, 0.3)
    theirs.set_position_target_local_ned_send(5, 1, 1, 1, 2503, 0.0, 0.0, 0.0, 1.0, 2.0, -0.5,
                                              0.0, 0.0, 0.0, 0.3, 0.0)
    assert ours.file.frames == theirs.file.frames
    assert ours.file.frames[0][2] & mav.MAVLINK_IFLAG_SIGNED
