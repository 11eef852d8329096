"""A swarm's states through a Zenoh router, express against batched: what the receiving
side pays per message, and what batching costs in latency.

    .venv/bin/python benchmarks/batching.py [--uavs 48] [--hosts 4] [--seconds 10]
        [--rounds 2] [--drain-hz 50]

``--hosts`` child processes (fleet hosts) each open ``uavs / hosts`` client sessions, as
many companions would, and put one ``UavState`` per session every 20 ms, one session
after the other in one loop (as a host's loop ticks its companions); they go through an
``infoswarm router`` (a child process) to the ground's client session in this process,
which takes every state through the receive rules (``Transport.subscribe``, as the ground
service does). Each round runs both variants one after the other: ``express`` (each
state sent on its own, Zenoh's ``express``: how ``Qos.STREAM`` was declared before) and
``batched`` (Zenoh's adaptive batching, ``Qos.STREAM`` now: a message waits only while
its link is busy, and then goes with the others queued behind it).

A third variant, ``drained``, is batched states taken as the ground's intake takes them
(:mod:`gcs.intake`): from a ring (``Transport.subscribe_drained``) drained at
``--drain-hz`` (the ground's ``intake_hz``), here in the benchmark's main thread, instead
of a callback per state on Zenoh's thread; its latency includes the wait in the ring (up
to a drain period) and is not comparable.

Prints per variant and round: states received per second and the share missed (sequence
numbers skipped), the latency from the put to the receive rules' accept (p50, p99; one
machine, one wall clock), and the CPU of the ground's process, of the router and of the
hosts (fractions of one core, ``/proc/<pid>/stat``). Compare within a round.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from infoswarm.procstat import cpu_seconds
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import UavState
from protocol.receive import Received
from protocol.testing import free_port
from protocol.transport import _QOS, DrainedSubscription, Qos, Subscription, Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

KEYS = MissionKeys("batching")
PERIOD_S = 0.02


def host(endpoint: str, first: int, count: int, seconds: float, express: bool) -> None:
    """A child process: ``count`` companions' sessions putting their states at 50 Hz."""
    priority, _ = _QOS[Qos.STREAM]
    _QOS[Qos.STREAM] = (priority, express)
    settings = ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint,))
    sessions = [Transport.open(settings, KEYS, uav_sender(u)) for u in range(first, first + count)]
    try:
        pubs = [t.publisher(KEYS.state(u), UavState, Qos.STREAM)
                for u, t in zip(range(first, first + count), sessions, strict=True)]
        for p in pubs:
            p.wait_matched(10.0)
        end = time.monotonic() + seconds
        next_at = time.monotonic()
        while next_at < end:
            for u, p in zip(range(first, first + count), pubs, strict=True):
                p.put(UavState(uav_id=u, position=(float(u), 2.0, 10.0),
                               velocity=(0.5, 0.0, 0.0), yaw=0.25, stamp=time.time()))
            next_at += PERIOD_S
            time.sleep(max(0.0, next_at - time.monotonic()))
    finally:
        for t in sessions:
            t.close()


STATE_RING = 8192  # the drained variant's ring, the ground's (gcs.service.STATE_RING)


def run(uavs: int, hosts: int, seconds: float, express: bool,
        drain_hz: float | None = None) -> dict[str, float]:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "router", "--listen", endpoint],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children: list[subprocess.Popen[bytes]] = []
    lat: list[float] = []
    lock = threading.Lock()

    def on_state(r: Received[UavState]) -> None:
        d = time.time() - r.body.stamp
        with lock:
            lat.append(d)

    try:
        time.sleep(1.0)
        with Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint,)),
                            KEYS, GCS) as ground:
            sub: Subscription[UavState] | DrainedSubscription[UavState]
            if drain_hz is None:
                sub = ground.subscribe(KEYS.all_states, UavState, on_state)
            else:
                sub = ground.subscribe_drained(KEYS.all_states, UavState, capacity=STATE_RING)
            drained = sub if isinstance(sub, DrainedSubscription) else None
            period = 1.0 / (drain_hz or 50.0)

            def wait(span: float) -> None:
                """Sleep ``span`` s in steps of ``period``, draining after each step."""
                end = time.monotonic() + span
                while (left := end - time.monotonic()) > 0:
                    time.sleep(min(period, left))
                    if drained is not None:
                        for r in drained.drain():
                            on_state(r)
            per = uavs // hosts
            warm = 3.0
            for h in range(hosts):
                first = h * per
                count = per if h < hosts - 1 else uavs - first
                children.append(subprocess.Popen(
                    [sys.executable, __file__, "--host", endpoint, str(first), str(count),
                     str(seconds + warm + 2.0), "1" if express else "0"]))
            wait(warm)
            with lock:
                lat.clear()
            missed0 = sub.rules.missed
            c0 = time.process_time()
            r0, h0 = cpu_seconds(router.pid), sum(cpu_seconds(c.pid) for c in children)
            w0 = time.monotonic()
            wait(seconds)
            span = time.monotonic() - w0
            ground_cpu = (time.process_time() - c0) / span
            router_cpu = (cpu_seconds(router.pid) - r0) / span
            hosts_cpu = (sum(cpu_seconds(c.pid) for c in children) - h0) / span
            with lock:
                got = sorted(lat)
            missed = sub.rules.missed - missed0
            for c in children:
                c.wait(timeout=30)
    finally:
        for c in children:
            if c.poll() is None:
                c.kill()
        router.terminate()
        router.wait(timeout=10)
    n = len(got)
    return {"rate": n / span, "missed": 100 * missed / max(n + missed, 1),
            "p50": 1e3 * got[n // 2], "p99": 1e3 * got[int(0.99 * (n - 1))],
            "ground": ground_cpu, "router": router_cpu, "hosts": hosts_cpu}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--host":
        endpoint, first, count, seconds, flag = sys.argv[2:7]
        host(endpoint, int(first), int(count), float(seconds), flag == "1")
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=48)
    ap.add_argument("--hosts", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--drain-hz", type=float, default=50.0,
                    help="the drained variant's drain rate (the ground's intake_hz)")
    a = ap.parse_args()
    print(f"{a.uavs} UAVs' states at 50 Hz from {a.hosts} host processes through a router "
          f"to the ground; {a.seconds:.0f} s per run")
    print(f"{'round':>5} {'variant':>8} {'states/s':>8} {'missed %':>8} {'p50 ms':>7} "
          f"{'p99 ms':>7} {'ground cpu':>10} {'router cpu':>10} {'hosts cpu':>9}")
    variants: tuple[tuple[str, bool, float | None], ...] = (
        ("express", True, None), ("batched", False, None), ("drained", False, a.drain_hz))
    results: dict[str, list[dict[str, float]]] = {name: [] for name, _, _ in variants}
    for r in range(1, a.rounds + 1):
        for name, express, drain_hz in variants:
            m = run(a.uavs, a.hosts, a.seconds, express, drain_hz)
            results[name].append(m)
            print(f"{r:>5} {name:>8} {m['rate']:>8.0f} {m['missed']:>8.2f} {m['p50']:>7.2f} "
                  f"{m['p99']:>7.2f} {m['ground']:>10.3f} {m['router']:>10.3f} "
                  f"{m['hosts']:>9.3f}", flush=True)
    pairs = [("batched", "express", ("ground", "router", "hosts", "p99")),
             ("drained", "batched", ("ground", "router", "hosts"))]
    for new_name, old_name, keys in pairs:
        for key in keys:
            ratio = [b[key] / e[key] for e, b in zip(results[old_name], results[new_name],
                                                      strict=True)]
            print(f"{new_name} / {old_name}, {key}: median {statistics.median(ratio):.2f} "
                  f"(rounds: {', '.join(f'{x:.2f}' for x in ratio)})")


if __name__ == "__main__":
    main()
