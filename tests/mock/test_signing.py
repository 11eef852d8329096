"""MAVLink 2 signing: agrees with pymavlink's signer, and survives the forged-timestamp attack
that pymavlink 2.4.50's own check_signature falls for."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock.signing import (
    NEW_STREAM_MAX_LAG,
    TICKS_PER_SECOND,
    Check,
    Signer,
    Verifier,
    sign_frame,
    signing_timestamp,
)

KEY = bytes(range(32))
NOW = signing_timestamp(time.time())


def _unsigned(sysid: int = 255) -> tuple[bytes, int]:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    msg = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    return msg.pack(mav), msg.crc_extra


def _pymavlink_signer(timestamp: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key = KEY
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 4
    mav.signing.timestamp = timestamp
    return mav


def test_our_signature_equals_pymavlinks() -> None:
    mav = _pymavlink_signer(NOW)
    msg = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    theirs = msg.pack(mav)
    raw, extra = _unsigned()
    ours = sign_frame(raw, extra, KEY, link_id=4, timestamp=NOW)
    assert ours == theirs
    assert Verifier(KEY).check(ours, NOW) is Check.OK


def test_unsigned_wrong_key_replay_and_stale_are_refused() -> None:
    raw, extra = _unsigned()
    v = Verifier(KEY)
    assert v.check(raw, NOW) is Check.UNSIGNED
    assert v.check(sign_frame(raw, extra, bytes(32), 0, NOW), NOW) is Check.BAD_SIGNATURE
    good = sign_frame(raw, extra, KEY, 0, NOW)
    assert v.check(good, NOW) is Check.OK
    assert v.check(good, NOW) is Check.REPLAYED  # the same frame again
    stale = sign_frame(raw, extra, KEY, 1, NOW - NEW_STREAM_MAX_LAG - 1)  # a new link id
    assert v.check(stale, NOW) is Check.STALE_STREAM
    tampered = bytearray(sign_frame(raw, extra, KEY, 0, NOW + 5))
    tampered[14] ^= 0x01  # a payload bit: the signature no longer matches
    assert v.check(bytes(tampered), NOW) is Check.BAD_SIGNATURE


def _forged_future_frame() -> bytes:
    """What an attacker without the key can send: the genuine sender's ids, a timestamp a
    year ahead, and a signature of six random bytes."""
    raw, extra = _unsigned()
    future = NOW + 365 * 24 * 3600 * TICKS_PER_SECOND
    signed = bytearray(sign_frame(raw, extra, bytes(32), 0, future))
    signed[-6:] = b"\x13\x37\x13\x37\x13\x37"
    return bytes(signed)


def test_forged_future_timestamp_does_not_lock_out_the_real_sender() -> None:
    raw, extra = _unsigned()
    v = Verifier(KEY)
    assert v.check(sign_frame(raw, extra, KEY, 0, NOW), NOW) is Check.OK
    assert v.check(_forged_future_frame(), NOW) is Check.BAD_SIGNATURE
    # the real sender goes on with its own clock and is still accepted
    assert v.check(sign_frame(raw, extra, KEY, 0, NOW + 10), NOW) is Check.OK


def test_pymavlink_2_4_50_falls_for_the_same_attack() -> None:
    """The bug this module exists to avoid; if pymavlink fixes it, this test says so."""
    receiver = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    receiver.signing.secret_key = KEY
    receiver.signing.timestamp = NOW
    raw, extra = _unsigned()
    assert receiver.check_signature(bytearray(sign_frame(raw, extra, KEY, 0, NOW)), 255, 190)
    assert not receiver.check_signature(bytearray(_forged_future_frame()), 255, 190)
    genuine = bytearray(sign_frame(raw, extra, KEY, 0, NOW + 10))
    locked_out = not receiver.check_signature(genuine, 255, 190)
    if not locked_out:
        pytest.fail("pymavlink no longer stores unverified timestamps: update docs/mock.md")
    assert Verifier(KEY).check(bytes(genuine), NOW) is Check.OK


def test_signer_timestamps_strictly_increase() -> None:
    raw, extra = _unsigned()
    signer = Signer(KEY)
    stamps = [int.from_bytes(signer.sign(raw, extra, NOW)[-12:-6], "little") for _ in range(5)]
    assert stamps == list(range(NOW, NOW + 5))
    v = Verifier(KEY)
    assert all(v.check(signer.sign(raw, extra, NOW), NOW) is Check.OK for _ in range(5))
