"""Intruders on the MAVLink link, over real UDP: a mock vehicle with a signing key, and the
companion's own pymavlink link (:class:`companion.link.mavlink.MavlinkLink`) signing with it.

The vehicle refuses and counts (``Endpoint.drops``) what is unsigned, signed with another
key, or replayed, and none of it reaches its command handler (``Endpoint.received``) or
changes the vehicle. The companion refuses and counts (``MavlinkLink.signing.refused``)
forged frames claiming to be the vehicle, and a forged frame dated a year ahead does not
lock the real vehicle out (pymavlink 2.4.50's own check would).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from companion.link.mavlink import MavlinkLink
from companion.link.signing import LinkSigning
from companion.settings import MavlinkSettings
from infoswarm.mavlink_signing import (
    TICKS_PER_SECOND,
    Check,
    Signer,
    sign_frame,
    signing_timestamp,
)
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet, MockSettings, free_port_block
from sim_bridge.mock.messages import Drop

KEY = bytes(range(32))
WRONG = bytes(range(1, 33))
TIMEOUT = 10.0


def _frame(msg: mavlink.MAVLink_message, src_system: int = 255,
           src_component: int = 190) -> tuple[bytes, int]:
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    return bytes(msg.pack(mav)), int(msg.crc_extra)


def _arm() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def _setpoint() -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1001_1100_0111,
        0, 0, 0, 5.0, 0.0, -3.0, 0, 0, 0, 0, 0)


@pytest.fixture
def vehicle() -> Iterator[MockFleet]:
    settings = MockSettings.model_validate({"signing": {"key_hex": KEY.hex()}})
    with MockFleet.start(count=1, base_port=free_port_block(1), settings=settings) as fleet:
        yield fleet


@pytest.fixture
def attacker() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        yield s
    finally:
        s.close()


def _drops(fleet: MockFleet, drop: Drop) -> int:
    with fleet.lock:
        return fleet.endpoints[0].drops[drop]


def _received(fleet: MockFleet) -> dict[str, int]:
    with fleet.lock:
        return dict(fleet.endpoints[0].received)


def test_unsigned_command_and_setpoint_are_refused_counted_and_never_obeyed(
        vehicle: MockFleet, attacker: socket.socket) -> None:
    before = _received(vehicle)
    for msg in (_arm(), _setpoint()):
        raw, _ = _frame(msg)
        attacker.sendto(raw, vehicle.address(0))
    wait_for(lambda: _drops(vehicle, Drop.UNSIGNED) >= 2, TIMEOUT)
    assert _received(vehicle) == before
    with vehicle.lock:
        assert not vehicle.vehicles[0].armed


def test_a_wrong_key_is_refused_and_counted(vehicle: MockFleet, attacker: socket.socket) -> None:
    before = _received(vehicle)
    now = signing_timestamp(time.time())
    for msg in (_arm(), _setpoint()):
        raw, extra = _frame(msg)
        attacker.sendto(sign_frame(raw, extra, WRONG, 0, now), vehicle.address(0))
    wait_for(lambda: _drops(vehicle, Drop.BAD_SIGNATURE) >= 2, TIMEOUT)
    assert _received(vehicle) == before
    with vehicle.lock:
        assert not vehicle.vehicles[0].armed


def test_a_replayed_signed_packet_is_refused_and_counted(
        vehicle: MockFleet, attacker: socket.socket) -> None:
    """A genuine signed request (the key's owner sent it) heard on the air and sent again."""
    request = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        0, 0, 0, 0, 0, 0)
    raw, extra = _frame(request)
    genuine = Signer(KEY).sign(raw, extra, signing_timestamp(time.time()))
    attacker.sendto(genuine, vehicle.address(0))
    wait_for(lambda: _received(vehicle).get("COMMAND_LONG", 0) == 1, TIMEOUT)
    for _ in range(3):
        attacker.sendto(genuine, vehicle.address(0))
    wait_for(lambda: _drops(vehicle, Drop.REPLAYED) >= 3, TIMEOUT)
    assert _received(vehicle).get("COMMAND_LONG", 0) == 1


def _link(fleet: MockFleet, key: bytes, tmp: Path) -> MavlinkLink:
    key_file = tmp / "uav.key"
    key_file.write_text(key.hex() + "\n")
    key_file.chmod(0o600)
    return MavlinkLink(MavlinkSettings(
        url=f"udpin:127.0.0.1:{fleet.base_port}", signing_key_file=key_file))


def test_the_companion_keeps_its_link_through_a_forged_future_timestamp(
        vehicle: MockFleet, attacker: socket.socket, tmp_path: Path) -> None:
    link = _link(vehicle, KEY, tmp_path)
    link.connect()
    try:
        assert link.wait_for_heartbeat(TIMEOUT)
        assert link.wait_for_position(0.0, TIMEOUT)
        assert link.signing is not None
        accepted = link.signing.accepted
        # spoofed as the vehicle (system 1, component 1), addressed to the companion's port:
        # a position a kilometre off, signed with no key and dated a year ahead
        fake = mavlink.MAVLink_global_position_int_message(
            0, 480_000_000, 90_000_000, 1_000_000, 500_000, 0, 0, 0, 0)
        raw, extra = _frame(fake, src_system=1, src_component=1)
        future = signing_timestamp(time.time()) + 365 * 24 * 3600 * TICKS_PER_SECOND
        forged = bytearray(sign_frame(raw, extra, WRONG, 0, future))
        forged[-6:] = b"\x13\x37\x13\x37\x13\x37"
        target = ("127.0.0.1", vehicle.base_port)
        attacker.sendto(bytes(forged), target)
        attacker.sendto(raw, target)  # and the same position unsigned
        wait_for(lambda: link.signing is not None and link.signing.refusals().get(
            Check.BAD_SIGNATURE.value, 0) >= 1 and link.signing.refusals().get(
            Check.UNSIGNED.value, 0) >= 1, TIMEOUT)
        # the real vehicle's signed telemetry is still believed, and the fake never was
        t0 = time.monotonic()
        assert link.wait_for_position(t0, TIMEOUT)
        wait_for(lambda: link.signing is not None and link.signing.accepted > accepted + 50,
                 TIMEOUT)
        fix = link.telemetry().fix
        assert fix is not None and abs(fix.lat_deg - 48.0) > 0.5
        assert set(link.signing.refusals()) == {Check.BAD_SIGNATURE.value, Check.UNSIGNED.value}
        # what the companion's status reports to the ground
        from companion.link.signing import signing_counters

        counters = signing_counters(link)
        assert set(counters) == {"mavlink_refused.bad_signature", "mavlink_refused.unsigned"}
        # and what the companion sent was signed: the vehicle refused nothing of it
        assert _drops(vehicle, Drop.UNSIGNED) == _drops(vehicle, Drop.BAD_SIGNATURE) == 0
        assert _received(vehicle).get("COMMAND_LONG", 0) > 0  # its stream requests
    finally:
        link.close()


def test_a_companion_with_the_wrong_key_hears_nothing_and_is_not_heard(
        vehicle: MockFleet, tmp_path: Path) -> None:
    link = _link(vehicle, WRONG, tmp_path)
    link.connect()
    try:
        assert link.signing is not None
        wait_for(lambda: link.signing is not None and link.signing.refusals().get(
            Check.BAD_SIGNATURE.value, 0) > 10, TIMEOUT)
        assert not link.wait_for_heartbeat(0.5)
        assert link.telemetry().fix is None
        wait_for(lambda: _drops(vehicle, Drop.BAD_SIGNATURE) > 0, TIMEOUT)
        assert _received(vehicle) == {}
    finally:
        link.close()


def test_setup_signing_provisions_a_vehicle_then_only_the_key_holder_may_change_it(
        attacker: socket.socket) -> None:
    """A vehicle without a key takes one by SETUP_SIGNING (the PX4-main way, which the mock
    follows), then refuses the unsigned; a second, unsigned SETUP_SIGNING (an intruder's
    key) is refused and counted; the key holder rotates it."""
    from companion.link.provision import provision

    port = free_port_block(1)
    with MockFleet.start(count=1, base_port=port, settings=MockSettings()) as fleet:
        done = provision(f"udpin:127.0.0.1:{port}", KEY, timeout_s=TIMEOUT)
        assert done.ok, done.detail
        with fleet.lock:
            assert fleet.endpoints[0].signing_changes == 1
        intruder = mavlink.MAVLink_setup_signing_message(1, 1, list(WRONG), 0)
        raw, _ = _frame(intruder)
        attacker.sendto(raw, fleet.address(0))
        wait_for(lambda: _drops(fleet, Drop.UNSIGNED) >= 1, TIMEOUT)
        with fleet.lock:
            assert fleet.endpoints[0].signing_changes == 1
        rotated = provision(f"udpin:127.0.0.1:{port}", WRONG, current_key=KEY,
                            timeout_s=TIMEOUT)
        assert rotated.ok, rotated.detail
        # and the old key no longer opens it
        stale = provision(f"udpin:127.0.0.1:{port}", KEY, current_key=KEY, timeout_s=1.0)
        assert not stale.ok


def test_a_signing_mock_process_refuses_and_reports_unsigned_commands(tmp_path: Path) -> None:
    """``infoswarm mock --signing-keys DIR`` as its own process: an unsigned arm and setpoint
    are refused, and its stop summary counts them per vehicle and kind."""
    import signal
    import subprocess
    import sys

    from infoswarm.fleetkeys import init

    fleet, _ = init(tmp_path / "fleet", [0])
    port = free_port_block(1)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where it sends: learn its address
    listener.bind(("127.0.0.1", port))
    listener.settimeout(TIMEOUT)
    proc = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "mock", "--count", "1", "--base-port",
         str(port), "--signing-keys", str(fleet.root / "mavlink")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        data, vehicle = listener.recvfrom(2048)
        assert data[0] == 0xFD and data[2] & 0x01  # MAVLink 2, signed
        for msg in (_arm(), _setpoint()):
            listener.sendto(_frame(msg)[0], vehicle)
        # then a genuine signed request: once its answer is back, the frames sent before it
        # (in order, on loopback) have been judged
        request = mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0, 0, 0, 0, 0, 0)
        raw, extra = _frame(request)
        listener.sendto(Signer(fleet.mavlink_key(0)).sign(
            raw, extra, signing_timestamp(time.time())), vehicle)
        parser = mavlink.MAVLink(None)
        LinkSigning(fleet.mavlink_key(0)).install(parser)

        def answered() -> bool:
            data, _ = listener.recvfrom(4096)
            msgs = parser.parse_buffer(data) or []
            return any(m.get_type() == "AUTOPILOT_VERSION" for m in msgs)

        wait_for(answered, TIMEOUT)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=TIMEOUT)
    finally:
        listener.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert proc.returncode == 0, out
    assert "vehicle 0: 2 unsigned" in out, out
