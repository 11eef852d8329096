"""The link under attack and under faults, over real UDP: fuzzed bytes, 20 % loss, a cut,
signing. Nothing crashes the loop, nothing bad moves the vehicle, every drop is counted."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mock_client import Client, Streamer
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock import MockFleet, MockSettings, free_port_block
from sim_bridge.mock.enums import MavCmd, MavResult
from sim_bridge.mock.messages import CRC_EXTRA
from sim_bridge.mock.settings import SigningSettings
from sim_bridge.mock.signing import sign_frame, signing_timestamp

KEY_HEX = "42" * 32


def _frame(msg: object, sysid: int = 245) -> bytes:
    raw: bytes = msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190))  # type: ignore[attr-defined]
    return raw


ARM = _frame(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0))
TAKEOFF = _frame(mavlink.MAVLink_command_long_message(1, 1, 22, 0, *([math.nan] * 7)))


def _mutations() -> st.SearchStrategy[bytes]:
    """Random bytes, and real commands truncated, bit-flipped, re-labelled or glued."""
    real = st.sampled_from([ARM, TAKEOFF])

    @st.composite
    def flipped(draw: st.DrawFn) -> bytes:
        raw = bytearray(draw(real))
        i = draw(st.integers(1, len(raw) - 1))
        raw[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(raw)

    @st.composite
    def unknown_id(draw: st.DrawFn) -> bytes:
        raw = bytearray(draw(real))
        msgid = draw(st.integers(0, 0xFFFFFF).filter(lambda m: m not in CRC_EXTRA))
        raw[7:10] = msgid.to_bytes(3, "little")
        return bytes(raw)

    truncated = real.flatmap(lambda r: st.integers(0, len(r) - 1).map(lambda n: r[:n]))
    return st.one_of(
        st.binary(min_size=0, max_size=300),
        st.binary(max_size=40).map(lambda b: b"\xfd" + b),
        truncated,
        flipped(),
        unknown_id(),
        st.lists(st.one_of(truncated, flipped(), st.binary(max_size=20)), max_size=5).map(b"".join),
    )


@pytest.fixture(scope="module")
def fuzz_target() -> Iterator[tuple[MockFleet, socket.socket]]:
    with MockFleet.start(count=1, base_port=0) as fleet:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        try:
            yield fleet, sock
        finally:
            sock.close()


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=_mutations())
def test_fuzzed_bytes_never_crash_and_never_move_the_vehicle(
    fuzz_target: tuple[MockFleet, socket.socket], data: bytes
) -> None:
    fleet, sock = fuzz_target
    offered = fleet.link(0).counters().inbound.offered
    sock.sendto(data, fleet.address(0))
    # wait until the loop has taken the datagram in (handling follows under the same lock)
    assert fleet.wait_until(lambda f: f.link(0).counters().inbound.offered > offered, 2.0)
    truth = fleet.truth(0)
    assert fleet.alive
    assert not truth.armed and truth.landed and truth.position_ned == (0.0, 0.0, 0.0)
    assert truth.mode_name == "AUTO.LOITER"


def test_fuzz_drops_were_counted(fuzz_target: tuple[MockFleet, socket.socket]) -> None:
    fleet, sock = fuzz_target
    for raw in (ARM[:-1] + bytes([ARM[-1] ^ 0xFF]), b"\xfd\x05", b"not mavlink"):
        sock.sendto(raw, fleet.address(0))
    # the loop handles them on its next wake-up
    assert fleet.wait_until(lambda f: f.link(0).counters().dropped.get("bad CRC", 0) > 0, 2.0)
    dropped = fleet.link(0).counters().dropped
    assert dropped["junk bytes"] > 0 and dropped["truncated frame"] > 0
    assert not fleet.truth(0).armed and fleet.alive


@pytest.mark.slow
def test_twenty_percent_loss_keeps_offboard_with_a_50_hz_stream() -> None:
    port = free_port_block(1)
    with MockFleet.start(count=1, base_port=port, seed=4) as fleet, Client(port) as c:
        c.wait("HEARTBEAT")
        assert c.command(MavCmd.COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
        assert c.command(MavCmd.NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", 10.0)
        with Streamer(c) as stream:
            stream.v = (1.0, 0.0, 0.0)
            assert fleet.wait_until(lambda f: f.truth(0).setpoint_age < 0.1, 2.0)
            for _ in range(10):  # a command may be lost too: retry as MAVSDK does
                if c.command(MavCmd.DO_SET_MODE, 1, 6, 0, timeout=0.3) == MavResult.ACCEPTED:
                    break
            assert fleet.truth(0).mode_name == "OFFBOARD"
            before = fleet.link(0).counters().inbound
            fleet.link(0).configure(loss=0.2)
            t_end = time.monotonic() + 5.0
            while time.monotonic() < t_end:
                assert fleet.truth(0).mode_name == "OFFBOARD"
                time.sleep(0.05)
        after = fleet.link(0).counters().inbound
        offered, lost = after.offered - before.offered, after.lost - before.lost
        assert offered > 200  # 5 s at 50 Hz
        assert 0.12 < lost / offered < 0.28  # the loss really happened (seeded)
        # and a cut longer than the loss timeout does end offboard
        fleet.link(0).cut(2.0)
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", 3.0)


def test_signed_vehicle_refuses_unsigned_and_forged_commands() -> None:
    settings_ = MockSettings(signing=SigningSettings(key_hex=KEY_HEX))
    key = bytes.fromhex(KEY_HEX)
    with MockFleet.start(count=1, base_port=0, settings=settings_) as fleet:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(2.0)
        try:
            now = signing_timestamp(time.time())
            wrong = sign_frame(ARM, CRC_EXTRA[76], bytes(32), 0, now)
            forged_future = bytearray(sign_frame(ARM, CRC_EXTRA[76], bytes(32), 0, now + 10**12))
            for raw in (ARM, wrong, bytes(forged_future)):
                sock.sendto(raw, fleet.address(0))
            assert fleet.wait_until(lambda f: sum(f.link(0).counters().dropped.values()) >= 3, 2.0)
            dropped = fleet.link(0).counters().dropped
            assert dropped == {"unsigned": 1, "bad signature": 2}
            assert not fleet.truth(0).armed
            # the genuine sender, after the forged future timestamp, still gets through
            sock.sendto(sign_frame(ARM, CRC_EXTRA[76], key, 0, now + 1), fleet.address(0))
            assert fleet.wait_until(lambda f: f.truth(0).armed, 2.0)
            # and the vehicle's own replies are signed with the key
            data, _ = sock.recvfrom(65535)
            receiver = mavlink.MAVLink(None)
            receiver.signing.secret_key = key
            msgs = receiver.parse_buffer(data)
            assert msgs and all(m.get_signed() for m in msgs)
        finally:
            sock.close()


def test_a_flood_of_garbage_slows_nothing_down_for_long() -> None:
    with MockFleet.start(count=1, base_port=0) as fleet:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            junk = [b"\xfd" * 1000, bytes(range(256)) * 4, ARM[:-1] * 20]
            t_sim = fleet.time
            for k in range(3000):
                sock.sendto(junk[k % 3], fleet.address(0))
            # the loop keeps stepping and the vehicle stays put
            assert fleet.wait_until(lambda f: f.time > t_sim + 0.5, 5.0)
            assert fleet.alive and not fleet.truth(0).armed
            dropped = fleet.link(0).counters().dropped
            assert dropped["unknown incompat flags"] > 0 and dropped["junk bytes"] > 0
        finally:
            sock.close()
