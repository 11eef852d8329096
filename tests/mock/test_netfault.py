"""The fault proxy (sim_bridge/netfault.py) against a real TCP echo server and a real Zenoh
router: the delay, the cap, the stall and the reset it claims, measured from outside."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from companion.testing import KEYS
from protocol.messages import UavStatus
from protocol.testing import LoopbackNet, wait_for
from protocol.zenoh_settings import ZenohMode, ZenohSettings
from sim_bridge.netfault import DatagramCut, LinkFault, Shape


@pytest.fixture
def echo() -> Iterator[int]:
    """A TCP echo server on 127.0.0.1; its port."""
    srv = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve(conn: socket.socket) -> None:
        with conn:
            while not stop.is_set():
                try:
                    data = conn.recv(65536)
                except OSError:
                    return
                if not data:
                    return
                conn.sendall(data)

    def accept() -> None:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            threading.Thread(target=serve, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    try:
        yield srv.getsockname()[1]
    finally:
        stop.set()
        srv.close()


@pytest.fixture
def proxy(echo: int) -> Iterator[LinkFault]:
    p = LinkFault.start(("127.0.0.1", echo), seed=1)
    try:
        yield p
    finally:
        p.close()


def connect(p: LinkFault) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", p.port), timeout=10.0)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def round_trip(s: socket.socket, payload: bytes) -> float:
    t0 = time.monotonic()
    s.sendall(payload)
    got = b""
    while len(got) < len(payload):
        chunk = s.recv(65536)
        assert chunk, "connection closed"
        got += chunk
    assert got == payload
    return time.monotonic() - t0


def test_delay_and_jitter_are_one_way_each_direction(proxy: LinkFault) -> None:
    with connect(proxy) as s:
        clean = round_trip(s, b"x")
        proxy.shape(delay_s=0.1, jitter_s=0.02)
        rtts = [round_trip(s, b"x") for _ in range(8)]
    assert clean < 0.05
    # two crossings of 0.1 +- 0.02 s each (plus the loaded machine's scheduling)
    assert all(0.16 <= r <= 0.24 + 0.1 for r in rtts), rtts
    assert max(rtts) - min(rtts) > 0.002  # jitter there is


def test_the_bandwidth_cap_serialises_the_bytes(proxy: LinkFault) -> None:
    proxy.shape(rate_bps=256_000)
    with connect(proxy) as s:
        took = round_trip(s, bytes(16_000))  # 128 kbit each way at 256 kbit/s: 0.5 s each
    # the bytes are pipelined as on a real link (50 ms of the rate per read): what the echo
    # sends back crosses while the rest goes up, so 0.5 s plus a chunk's 50 ms, not 1 s
    assert 0.5 <= took <= 2.0


def test_a_stall_holds_everything_then_delivers_it_in_order(proxy: LinkFault) -> None:
    with connect(proxy) as s:
        round_trip(s, b"warm")
        proxy.stall(1.0)
        took = round_trip(s, b"held")
    assert 0.95 <= took <= 2.5


def test_a_reset_cuts_the_connection(proxy: LinkFault) -> None:
    with connect(proxy) as s:
        round_trip(s, b"x")
        assert proxy.reset() == 1
        with pytest.raises((ConnectionResetError, AssertionError, BrokenPipeError)):
            for _ in range(3):
                round_trip(s, b"y")
                time.sleep(0.05)


def test_bad_shapes_are_refused_with_the_fields_named() -> None:
    with pytest.raises(ValueError, match="jitter_s"):
        Shape(delay_s=0.1, jitter_s=0.2)
    with pytest.raises(ValueError, match="rate_bps"):
        Shape(rate_bps=0.0)


def test_a_zenoh_client_behind_the_proxy_is_partitioned_and_comes_back() -> None:
    net = LoopbackNet(KEYS)
    net.listener(None, mode=ZenohMode.ROUTER)
    port = int(net.endpoint.rsplit(":", 1)[1])
    proxy = LinkFault.start(("127.0.0.1", port))
    try:
        got: list[float] = []
        listener = net.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(net.endpoint,)), None)
        listener.subscribe(KEYS.status(1), UavStatus, lambda r: got.append(time.monotonic()))
        behind = net.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(proxy.endpoint,),
                                        lease_ms=2000), "uav/1")
        pub = behind.publisher(KEYS.status(1), UavStatus)
        status = UavStatus(uav_id=1, lifecycle="ready", mode="hold", armed=False,
                           link_age_s=0.1)

        def put() -> None:
            pub.put(status)
            time.sleep(0.05)

        wait_for(lambda: got, 10.0, every=put)
        proxy.stall(None)
        time.sleep(0.3)  # what was in flight lands
        n = len(got)
        for _ in range(20):
            put()
        assert len(got) == n  # partitioned: nothing passes
        proxy.heal()
        proxy.reset()  # and the connection is cut: Zenoh reconnects through the proxy
        wait_for(lambda: len(got) > n, 20.0, every=put)
        assert proxy.stats.connections >= 2
    finally:
        proxy.close()
        net.close_all()


def test_a_capped_link_that_heals_drains_its_queue_at_once(proxy: LinkFault) -> None:
    """What waits at 8 kbit/s leaves as soon as the cap is lifted, not at the old rate (the
    fault matrix's 64 kbit/s row: the link back clean, the backlog must not hold it)."""
    proxy.shape(rate_bps=8_000)
    with connect(proxy) as s:
        s.sendall(bytes(8_000))  # 8 s at 8 kbit/s, each way
        time.sleep(0.5)
        proxy.shape()
        t0 = time.monotonic()
        got = 0
        while got < 8_000:
            chunk = s.recv(65536)
            assert chunk
            got += len(chunk)
        assert time.monotonic() - t0 < 1.0


def test_a_slow_link_holds_a_bounded_backlog(echo: int) -> None:
    """What waits in the proxy is bounded: a sender that offers more than the cap blocks."""
    p = LinkFault.start(("127.0.0.1", echo), buffer_bytes=16 * 1024)
    try:
        p.shape(rate_bps=64_000)
        with connect(p) as s:
            s.setblocking(False)
            sent = 0
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                try:
                    sent += s.send(bytes(4096))
                except BlockingIOError:
                    time.sleep(0.01)
            # the sender offered megabytes (the kernel's socket buffers take them); the proxy
            # took in 2 s at 64 kbit/s (16 kB) plus its 16 KiB buffer and one read's chunk
            assert sent > 1_000_000
            assert p.stats.bytes_up <= 16_000 + 16 * 1024 + 64 * 1024
    finally:
        p.close()


def test_the_datagram_cut_relays_both_ways_and_drops_while_cut() -> None:
    """A vehicle that sends to a fixed port and answers whoever talks to it, a companion on
    another port; the relay in between passes both ways, then drops everything for 0.3 s."""
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    companion.bind(("127.0.0.1", 0))
    for s in (vehicle, companion):
        s.settimeout(0.5)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    listen = probe.getsockname()[1]
    probe.close()
    relay = DatagramCut.start(listen, companion.getsockname()[1])
    try:
        vehicle.sendto(b"heartbeat", ("127.0.0.1", listen))
        data, relay_addr = companion.recvfrom(100)
        assert data == b"heartbeat"
        companion.sendto(b"setpoint", relay_addr)  # the companion answers who spoke
        data, addr = vehicle.recvfrom(100)
        assert data == b"setpoint" and addr[1] == listen  # from the port it sends to
        relay.cut(0.3)
        vehicle.sendto(b"lost", ("127.0.0.1", listen))
        companion.sendto(b"lost too", relay_addr)
        with pytest.raises(TimeoutError):
            companion.recvfrom(100)
        with pytest.raises(TimeoutError):
            vehicle.recvfrom(100)
        assert relay.dropped == 2
        wait_for(lambda: not relay.is_cut, 1.0)
        vehicle.sendto(b"back", ("127.0.0.1", listen))
        assert companion.recvfrom(100)[0] == b"back"
    finally:
        relay.close()
        vehicle.close()
        companion.close()
