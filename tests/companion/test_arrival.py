"""companion.link.arrival: a datagram's arrival from the kernel's stamp, and a fix's boot
stamp mapped from it however long the datagram waited to be read (real UDP sockets)."""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Iterator

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from companion.link.arrival import ArrivalStamps
from companion.link.mavlink import MavlinkLink
from companion.settings import MavlinkSettings
from protocol.testing import wait_for
from sim_bridge.mock import free_port_block

pytestmark = [pytest.mark.skipif(not sys.platform.startswith("linux"),
                                 reason="SIOCGSTAMP is Linux's"),
              pytest.mark.usefixtures("stamping")]  # on before the first datagram

WAIT_S = 0.06  # how long a datagram is left in its socket before it is read


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    """A receiving socket (non-blocking, as the link's) and a sender to it."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx.connect(rx.getsockname())
    try:
        yield rx, tx
    finally:
        rx.close()
        tx.close()


@pytest.mark.parametrize(("in_socket_s", "after_read_s"), [(WAIT_S, 0.0), (0.01, WAIT_S)],
                         ids=["left waiting in its socket", "reader preempted after its read"])
def test_a_datagram_arrived_when_it_was_sent(
    pair: tuple[socket.socket, socket.socket], in_socket_s: float, after_read_s: float,
) -> None:
    """However long a datagram waited to be read, and however long after its read the
    stamp is carried over to the reader's clock (a busy computer runs the reader late
    between the two), its arrival is when it was sent."""
    rx, tx = pair
    stamps = ArrivalStamps()
    stamps.enable(rx.fileno())
    for _ in range(3):
        before = time.monotonic()
        tx.send(b"fix")
        after = time.monotonic()  # (a loaded machine may run this test late in between)
        time.sleep(in_socket_s)
        rx.recv(64)
        read_at = time.monotonic()
        time.sleep(after_read_s)
        arrived = stamps.arrived(rx.fileno(), read_at)
        assert before - 0.001 <= arrived <= after + 0.001, (arrived - before, after - before)
        assert read_at - arrived >= in_socket_s - 0.001
    assert (stamps.stamped, stamps.unstamped) == (3, 0)


def test_a_thread_switch_between_the_clocks_is_not_counted_as_waiting(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    """The reader loses the interpreter for 5 ms between reading its clock and the real-time
    clock (another thread's switch interval): the clocks are read again, and the arrival is
    still when the datagram was sent, not 5 ms before."""
    rx, tx = pair
    switched = [True]

    def wall() -> float:
        if switched[0]:
            switched[0] = False
            time.sleep(0.005)
        return time.time()

    stamps = ArrivalStamps(wall=wall)
    stamps.enable(rx.fileno())
    before = time.monotonic()
    tx.send(b"fix")
    after = time.monotonic()
    time.sleep(0.01)
    rx.recv(64)
    arrived = stamps.arrived(rx.fileno(), time.monotonic())
    assert not switched[0]  # the switch happened, in the carrying over
    assert before - 0.001 <= arrived <= after + 0.001, (arrived - before, after - before)


def test_without_a_stamp_the_read_time_is_the_arrival(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    rx, tx = pair
    read_fd, write_fd = os.pipe()  # not a socket: no stamps, and not asked again
    try:
        stamps = ArrivalStamps()
        assert stamps.arrived(read_fd, 5.0) == 5.0
        assert stamps.arrived(read_fd, 6.0) == 6.0
        assert stamps.arrived(None, 7.0) == 7.0  # a transport without a descriptor
        assert (stamps.stamped, stamps.unstamped) == (0, 3)
    finally:
        os.close(read_fd)
        os.close(write_fd)
    # a real-time clock that stepped between the stamp and the read: the read time
    for step_s in (-5.0, +5.0):
        stepped = ArrivalStamps(wall=lambda s=step_s: time.time() + s)  # type: ignore[misc]
        stepped.enable(rx.fileno())
        tx.send(b"y")
        time.sleep(0.01)
        rx.recv(64)
        assert stepped.arrived(rx.fileno(), 100.0) == 100.0


def test_a_fix_read_late_is_mapped_to_its_arrival_not_its_read() -> None:
    """The link's socket holds a GLOBAL_POSITION_INT for 60 ms before the read (a busy
    companion computer): the fix is taken when it arrived, not when it was read. Its
    ``received_at`` stays the read: it is when the companion knew it."""
    port = free_port_block(1)
    link = MavlinkLink(MavlinkSettings(url=f"udpin:127.0.0.1:{port}"))
    link.connect(receive_thread=False)
    autopilot = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.connect(("127.0.0.1", port))
        heartbeat = autopilot.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                               0, 0, mav.MAV_STATE_STANDBY)
        tx.send(heartbeat.pack(autopilot))
        wait_for(lambda: link.read() or link.telemetry().system_id == 1, 5.0)
        booted = time.monotonic() - 1.0  # the autopilot's boot, on our clock
        for _ in range(5):
            taken = time.monotonic()
            fix = autopilot.global_position_int_encode(round((taken - booted) * 1e3), 473977420,
                                                       85455940, 488_000, 10_000, 0, 0, 0, 0)
            tx.send(fix.pack(autopilot))
            sent = time.monotonic()
            time.sleep(WAIT_S)
            assert link.read()  # a new position
            got = link.telemetry().fix
            assert got is not None
            assert got.received_at - got.taken_at >= WAIT_S - 0.002
            # between its boot stamp (1 ms steps) and its arrival, however late it was read
            assert taken - 0.001 <= got.taken_at <= sent + 0.001, (got.taken_at - taken)
    finally:
        tx.close()
        link.close()
