"""companion.link.datagrams: a read parsed frame by frame gives what parse_char gives."""

from __future__ import annotations

import os
import random
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from companion.link.datagrams import parse_read, split_frames

KEY = bytes(range(32))


def _sender(signed: bool, system: int = 1) -> Any:
    m = mav.MAVLink(None, srcSystem=system, srcComponent=1)
    if signed:
        m.signing.secret_key = KEY
        m.signing.link_id = 3
        m.signing.sign_outgoing = True
        m.signing.timestamp = 10**9
    return m


def _receiver(signed: bool) -> Any:
    r = mav.MAVLink(None)
    r.robust_parsing = True  # as mavutil sets it
    if signed:
        r.signing.secret_key = KEY
        r.signing.allow_unsigned_callback = lambda mav_, msg_id: msg_id == 0  # heartbeats
    return r


def _messages(rng: random.Random) -> list[Any]:
    return [
        mav.MAVLink_global_position_int_message(
            rng.randrange(2**32), rng.randrange(-900000000, 900000000), 85455940,
            rng.randrange(-1000, 100000), 4000, rng.randrange(-500, 500), 0, 30, 65535),
        mav.MAVLink_heartbeat_message(2, 12, 129, rng.randrange(2**32), 4, 3),
        mav.MAVLink_attitude_message(rng.randrange(2**32), 0.1, -0.2, rng.uniform(-3, 3),
                                     0.0, 0.0, 0.0),
        mav.MAVLink_command_ack_message(176, 0, 0, 0, 255, 0),
        mav.MAVLink_extended_sys_state_message(0, rng.randrange(5)),
        mav.MAVLink_statustext_message(6, b"hello", 0, 0),
    ]


def _summary(msgs: list[Any]) -> list[tuple[str, bytes]]:
    return [(m.get_type(), bytes(m.get_msgbuf())) for m in msgs]


def _counters(r: Any) -> tuple[int, ...]:
    s = r.signing
    return (r.total_bytes_received, r.total_packets_received, r.total_receive_errors,
            s.goodsig_count, s.badsig_count, s.unsigned_count, s.reject_count)


def _reads(rng: random.Random, signed: bool) -> list[bytes]:
    """Reads of whole frames, some damaged: a flipped byte, a cut, a stray prefix."""
    out = []
    for _ in range(300):
        sender = _sender(signed and rng.random() < 0.9, system=rng.choice([1, 1, 1, 7]))
        frames = [m.pack(sender) for m in rng.sample(_messages(rng), rng.randint(1, 3))]
        data = bytearray(b"".join(frames))
        fault = rng.random()
        if fault < 0.1:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif fault < 0.15:
            data = data[: rng.randrange(1, len(data))]
        elif fault < 0.2:
            data = bytearray(b"\x55") + data
        out.append(bytes(data))
    return out


@pytest.mark.parametrize("signed", [False, True])
def test_the_same_messages_and_counters_as_parse_char(signed: bool) -> None:
    rng = random.Random(11 + signed)
    reads = _reads(rng, signed)
    fast, slow = _receiver(signed), _receiver(signed)
    for data in reads:
        want = []
        msg = slow.parse_char(data)
        while msg is not None:
            want.append(msg)
            msg = slow.parse_char(b"")
        assert _summary(parse_read(fast, data)) == _summary(want)
        assert _counters(fast) == _counters(slow)
    kinds = {t for data in reads for t, _ in _summary(parse_read(_receiver(signed), data))}
    assert "BAD_DATA" in kinds and "GLOBAL_POSITION_INT" in kinds


def test_split_frames_takes_whole_v2_frames_only() -> None:
    m = _sender(False)
    a = mav.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3).pack(m)
    b = mav.MAVLink_attitude_message(1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(m)
    assert split_frames(a + b) == [(0, len(a)), (len(a), len(a) + len(b))]
    assert split_frames((a + b)[:-1]) is None  # cut
    assert split_frames(b"\xfe" + a[1:]) is None  # MAVLink 1 marker
    assert split_frames(a[:2] + bytes([a[2] | 0x02]) + a[3:]) is None  # unknown flag
    assert split_frames(b"") == []
