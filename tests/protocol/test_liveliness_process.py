"""A companion process that goes away without closing its session.

Killed, its kernel closes its sockets and its token goes at once. Frozen (SIGSTOP: what a
hung computer, a power cut or a radio out of range look like from the other end), its
sockets stay open and its token goes when the lease *it announced* runs out: each process
sets its own ``lease_ms`` for how soon the others notice it silent.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator

import pytest

from protocol.channels import BoundedQueue
from protocol.keys import GCS, MissionKeys
from protocol.testing import LoopbackNet
from protocol.transport import AliveChange, AliveWatch
from protocol.zenoh_settings import ZenohSettings

KEYS = MissionKeys("test")
LEASE_MS = 1000

CHILD = textwrap.dedent("""
    import sys, time
    from protocol.keys import MissionKeys, uav_sender
    from protocol.transport import Transport
    from protocol.zenoh_settings import ZenohSettings
    keys = MissionKeys("test")
    settings = ZenohSettings(connect=(sys.argv[1],), lease_ms=int(sys.argv[2]))
    transport = Transport.open(settings, keys, uav_sender(9))
    transport.declare_alive(keys.alive_uav(9))
    time.sleep(60)
""")


@pytest.fixture
def ground() -> Iterator[tuple[LoopbackNet, AliveWatch, BoundedQueue[AliveChange]]]:
    net = LoopbackNet(KEYS)
    try:
        # the ground's own lease is Zenoh's 10 s: what counts is the silent side's
        gcs = net.open(ZenohSettings(listen=(net.endpoint,)), GCS)
        events: BoundedQueue[AliveChange] = BoundedQueue()
        watch = gcs.watch_alive(KEYS.all_alive_uavs, events.put)
        yield net, watch, events
    finally:
        net.close_all()


def companion(endpoint: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", CHILD, endpoint, str(LEASE_MS)])


def seconds_to_leave(proc: subprocess.Popen[bytes], events: BoundedQueue[AliveChange],
                     how: signal.Signals) -> float:
    try:
        joined = events.get(timeout=20.0)
        assert joined is not None and joined.alive and joined.key == KEYS.alive_uav(9)
        proc.send_signal(how)
        t0 = time.monotonic()
        left = events.get(timeout=10 * LEASE_MS / 1000)
        assert left is not None and not left.alive and left.key == KEYS.alive_uav(9)
        return time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait(timeout=10)


@pytest.mark.slow
def test_a_killed_companion_leaves_at_once(
    ground: tuple[LoopbackNet, AliveWatch, BoundedQueue[AliveChange]],
) -> None:
    net, watch, events = ground
    assert seconds_to_leave(companion(net.endpoint), events, signal.SIGKILL) < 0.5
    assert watch.alive_uavs() == set()


@pytest.mark.slow
def test_a_frozen_companion_leaves_when_its_lease_runs_out(
    ground: tuple[LoopbackNet, AliveWatch, BoundedQueue[AliveChange]],
) -> None:
    net, watch, events = ground
    took = seconds_to_leave(companion(net.endpoint), events, signal.SIGSTOP)
    assert 0.5 * LEASE_MS / 1000 <= took <= 2.5 * LEASE_MS / 1000
    assert watch.alive_uavs() == set()
