"""A companion process that dies without closing its session: its token goes with the lease."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from protocol.channels import BoundedQueue
from protocol.keys import GCS, MissionKeys
from protocol.testing import LoopbackNet
from protocol.transport import AliveChange, ZenohSettings

KEYS = MissionKeys("test")
LEASE_MS = 1000

CHILD = textwrap.dedent("""
    import sys, time
    from protocol.keys import MissionKeys, uav_sender
    from protocol.transport import Transport, ZenohSettings
    keys = MissionKeys("test")
    settings = ZenohSettings(connect=(sys.argv[1],), lease_ms=int(sys.argv[2]))
    transport = Transport.open(settings, keys, uav_sender(9))
    transport.declare_alive(keys.alive_uav(9))
    print("ready", flush=True)
    time.sleep(60)
""")


@pytest.mark.slow
def test_a_killed_process_leaves_within_its_lease() -> None:
    net = LoopbackNet(KEYS)
    proc: subprocess.Popen[str] | None = None
    try:
        gcs = net.open(ZenohSettings(listen=(net.endpoint,), lease_ms=LEASE_MS), GCS)
        events: BoundedQueue[AliveChange] = BoundedQueue()
        gcs.watch_alive(KEYS.all_alive_uavs, events.put)
        proc = subprocess.Popen([sys.executable, "-c", CHILD, net.endpoint, str(LEASE_MS)],
                                stdout=subprocess.PIPE, text=True)
        joined = events.get(timeout=20.0)
        assert joined is not None and joined.alive and joined.key == KEYS.alive_uav(9)
        proc.kill()  # SIGKILL: no goodbye on the wire
        killed_at = time.monotonic()
        left = events.get(timeout=10 * LEASE_MS / 1000)
        assert left is not None and not left.alive and left.key == KEYS.alive_uav(9)
        assert time.monotonic() - killed_at < 3 * LEASE_MS / 1000
    finally:
        if proc is not None:
            proc.kill()
            proc.wait(timeout=10)
            if proc.stdout is not None:
                proc.stdout.close()
        net.close_all()
