"""Benchmarks of the companion daemon (issue 5, "Speed"): prints medians and p99.

One ``infoswarm companion`` process flies a mock vehicle in formation at 50 Hz, with five
neighbours publishing their states at 50 Hz (from this process, over a Zenoh router on
loopback), the target at 20 Hz. Per run of ``--seconds`` it measures:

- latency, from a position message (GLOBAL_POSITION_INT) received by the link's thread
  to the setpoint it produced sent (the daemon's own clock; p50 and p99 over the last 500
  setpoints, read from its status);
- CPU of the companion process, user + system time over the run, in % of one core
  (``/proc/<pid>/stat``).

Targets: latency p99 <= 5 ms; CPU <= 3 % of one core (issue 11; 5 % before it). Run::

    .venv/bin/python benchmarks/companion.py [--runs 3] [--seconds 10]

With ``--detections`` every run is a pair, interleaved: the companion without a detector,
then with detections on (``[companion.detections]``) and a local detector (this process)
sending it 30 camera datagrams a second on its UDP port; it prints both and the
difference (the cost of the sensor seam: receive, parse, judge, pose, publish).

With ``--busy-cores`` every round runs the companion twice: on the machine as it is, then
with every core kept from idling (one spinning process per core at nice 19, which takes only
what nothing else wants); it prints both and their ratio. On this machine (a KVM guest on a
shared host) the same work costs several times more after a sleep than back to back, and
less so when the cores never idle: a core that idles is lent to the host's other guests,
which leave its caches cold (docs/companion.md, "The machine's share"). The ratio says how
much of the companion's figure is that, not the code.

With ``--variant 'LABEL;KEY=VALUE;...'`` (repeatable) every round runs the companion once per
variant, in order, each with those variables in its environment (e.g. ``PYTHONPATH=`` an
older checkout, ``ZENOH_RUNTIME=...``): old and new code measured interleaved in one run,
then the medians per variant and the median of each variant's differences to the first.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

# this file is named like the package it measures: keep its folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

from companion.testing import ORIGIN, Network, make_plan, still  # noqa: E402
from infoswarm.procstat import cpu_seconds, stat_cpu_seconds  # noqa: E402
from protocol.keys import uav_sender  # noqa: E402
from protocol.messages import (  # noqa: E402
    AckResult,
    CommandKind,
    Envelope,
    Header,
    Lifecycle,
    UavState,
)
from protocol.security import DemoFleet  # noqa: E402
from protocol.testing import wait_for  # noqa: E402
from protocol.transport import Qos  # noqa: E402
from sim_bridge.mock import MockFleet, MockSettings, free_port_block  # noqa: E402

PREFIX = os.environ.get("COMPANION_PREFIX", "").split()  # e.g. a profiler
NEIGHBOURS = 5
CPU_TARGET = 3.0  # % of one core, issue 11
OFFSETS = [(0.0, 0.0, 4.0), *[(6.0 * k, 8.0, 4.0) for k in range(1, 6)]]


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds per OS thread of a process (name from comm, tid appended)."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            out[f"{name}/{task.name}"] = stat_cpu_seconds(task / "stat")
        except OSError:
            continue
    return out


def neighbours(network: Network, stop: threading.Event, count: int) -> threading.Thread:
    """UAVs 1..count hold their slots about the target and publish their states at 50 Hz."""
    pubs = []
    for uav in range(1, count + 1):
        t = network.client(uav_sender(uav))
        pubs.append((uav, t.publisher(t.keys.state(uav), UavState, Qos.STREAM)))

    def loop() -> None:
        next_at = time.monotonic()
        while not stop.is_set():
            now = time.time()
            for uav, pub in pubs:
                o = OFFSETS[uav]
                pub.put(UavState(uav_id=uav, position=o, velocity=(0.0, 0.0, 0.0), yaw=0.0,
                                 stamp=now))
            next_at += 0.02
            stop.wait(max(0.0, next_at - time.monotonic()))

    thread = threading.Thread(target=loop, name="neighbours", daemon=True)
    thread.start()
    return thread


def detector(port: int, stop: threading.Event, rate_hz: float = 30.0) -> threading.Thread:
    """A local detector: camera datagrams at ``rate_hz`` to 127.0.0.1:``port``, each
    exposed 5 ms before it is sent (as a detector's processing would)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def loop() -> None:
        next_at = time.monotonic()
        k = 0
        while not stop.is_set():
            k += 1
            datagram = {"v": 1, "exposure_unix": time.time() - 0.005, "measurement": {
                "kind": "camera", "u_px": 600.0 + k % 50, "v_px": 350.0,
                "covariance": [[6.0, 0.0], [0.0, 6.0]]}}
            sock.sendto(json.dumps(datagram).encode(), ("127.0.0.1", port))
            next_at += 1.0 / rate_hz
            stop.wait(max(0.0, next_at - time.monotonic()))
        sock.close()

    thread = threading.Thread(target=loop, name="detector", daemon=True)
    thread.start()
    return thread


def one_run(
    seconds: float, count: int = NEIGHBOURS, detections: bool = False, secure: bool = False,
    env: dict[str, str] | None = None,
) -> tuple[float, float, float, int]:
    """(latency p50 ms, latency p99 ms, CPU %, detections published) of one companion
    flying with ``count`` neighbours (the plan has 6 slots; with fewer neighbours the
    others are stale), with a local detector at 30 Hz if ``detections``. ``secure``: every
    session over a throwaway fleet's mutual TLS and ACL, MAVLink signed both ways. ``env``:
    variables added to the companion's environment."""
    detection_port = free_port_block(1)
    with tempfile.TemporaryDirectory() as tmp:
        fleet_keys = (DemoFleet.make(Path(tmp) / "fleet", range(NEIGHBOURS + 1),
                                     "tls/127.0.0.1:7447") if secure else None)
        network = Network(fleet_keys)
        mock = MockSettings.model_validate(
            {"signing": {"key_dir": str(fleet_keys.fleet.root / "mavlink")}}
            if fleet_keys else {})
        fleet = MockFleet.start(count=1, base_port=free_port_block(1), settings=mock)
        stop = threading.Event()
        cfg = Path(tmp) / "companion.toml"
        secured = "" if fleet_keys is None else (
            f'config_file = "{fleet_keys.zenoh_config("uav-0")}"\n[companion.mavlink]\n'
            f'signing_key_file = "{fleet_keys.fleet.mavlink_key_path(0)}"\n')
        cfg.write_text(
            "[companion]\nmission = \"ctest\"\n[companion.zenoh]\nmode = \"client\"\n"
            f"connect = [\"{network.net.endpoint}\"]\n{secured}[companion.origin]\n"
            f"lat_deg = {ORIGIN.lat_deg}\nlon_deg = {ORIGIN.lon_deg}\nalt_m = {ORIGIN.alt_m}\n"
            + (f"[companion.detections]\nenabled = true\nudp_port = {detection_port}\n"
               if detections else "")
        )
        log = (Path(tmp) / "companion.log").open("wb")
        proc = subprocess.Popen(
            [*PREFIX, sys.executable, "-m", "infoswarm.cli", "companion", "--config", str(cfg),
             "--uav-id", "0", "--sensor", "camera", "--mavlink",
             f"udpin:127.0.0.1:{fleet.base_port}"],
            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})},
            # a variant's PYTHONPATH must win over the working directory, which ``-m``
            # puts first on the path: the companion then starts in the run's own folder
            cwd=tmp if env and "PYTHONPATH" in env else None,
        )
        try:
            ground = network.ground()
            ground.set_plan(make_plan(OFFSETS, list(range(NEIGHBOURS + 1))))
            ground.feed_target(still((0.0, 0.0, 0.0)))
            neighbours(network, stop, count)
            wait_for(lambda: (s := ground.status(0)) is not None
                     and s.lifecycle is Lifecycle.READY, 30.0)
            assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
            wait_for(lambda: (s := ground.status(0)) is not None
                     and s.lifecycle is Lifecycle.ARMED, 5.0)
            ack = ground.command(CommandKind.START_FORMATION, 0)
            assert ack.result is AckResult.ACCEPTED, ack
            if detections:
                detector(detection_port, stop)
            time.sleep(2.0)  # the formation under way, the latency window refilled
            published0 = _published(ground.status(0))
            cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
            threads0 = thread_cpu(proc.pid)
            time.sleep(seconds)
            cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0) * 100.0
            if os.environ.get("COMPANION_THREADS"):
                threads1 = thread_cpu(proc.pid)
                for name, c in sorted(threads1.items(), key=lambda kv: -kv[1]):
                    used = (c - threads0.get(name, 0.0)) / seconds * 100
                    if used > 0:
                        print(f"  thread {name}: {used:.2f} %")
            status = ground.status(0)
            assert status is not None and status.lifecycle is Lifecycle.IN_FORMATION
            if count == NEIGHBOURS:
                assert status.failsafe.value == "none", status.failsafe
            p50 = status.counters["latency_p50_us"] / 1000.0
            p99 = status.counters["latency_p99_us"] / 1000.0
            if detections:
                bad = {k: v for k, v in status.counters.items()
                       if k.startswith("detections.dropped.")}
                assert not bad, bad
            return p50, p99, cpu, _published(status) - published0
        finally:
            stop.set()
            proc.terminate()
            proc.wait(timeout=10)
            log.close()
            network.close()
            fleet.close()


def _published(status: object) -> int:
    counters = getattr(status, "counters", {})
    return int(counters.get("detections.published", 0))


def compare_detections(runs: int, seconds: float, count: int) -> int:
    """Pairs of runs, off then on, interleaved; medians and the median difference."""
    pairs = []
    for k in range(1, runs + 1):
        off, on = one_run(seconds, count), one_run(seconds, count, detections=True)
        pairs.append((off, on))
        print(f"pair {k}: off CPU {off[2]:.2f} %, p99 {off[1]:.3f} ms | on CPU {on[2]:.2f} %, "
              f"p99 {on[1]:.3f} ms, {on[3] / seconds:.1f} detections/s published")
    med = statistics.median
    print(f"\ncompanion at 50 Hz with {count} neighbours, detections off vs on (30 Hz camera), "
          f"median of {runs} interleaved pairs of {seconds:.0f} s")
    print(f"  CPU off {med(p[0][2] for p in pairs):.2f} %, on {med(p[1][2] for p in pairs):.2f} %"
          f" of one core; difference (median of pairs) "
          f"{med(p[1][2] - p[0][2] for p in pairs):+.2f} points")
    print(f"  latency p99 off {med(p[0][1] for p in pairs):.3f} ms, "
          f"on {med(p[1][1] for p in pairs):.3f} ms (target <= 5 ms)")
    return 0


@contextlib.contextmanager
def cores_kept_busy() -> Iterator[None]:
    """One process per core spinning at nice 19 for the block: no core idles, and nothing
    that wants a core waits for them (nice 19 weighs 15 against nice 0's 1024)."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                                 preexec_fn=lambda: os.nice(19))
                for _ in range(os.cpu_count() or 1)]
    try:
        time.sleep(0.5)
        yield
    finally:
        for p in spinners:
            p.kill()
            p.wait()


def wake_cost_us(gap_s: float, samples: int) -> float:
    """Median thread CPU (us) of a fixed piece of a tick's work, five neighbours' states
    judged as far as their envelopes' validation, each time after sleeping ``gap_s``."""
    envelope = Envelope[UavState]
    payload = envelope(
        header=Header(schema_version=1, sender=uav_sender(3), boot="0123456789abcdef", seq=5,
                      stamp=time.time()),
        body=UavState(uav_id=3, position=(1.5, 2.25, 4.0), velocity=(0.1, 0.2, 0.0), yaw=0.5,
                      stamp=time.time())).model_dump_json().encode()
    costs = []
    for _ in range(samples):
        if gap_s:
            time.sleep(gap_s)
        t = time.thread_time_ns()
        for _ in range(5):
            envelope.model_validate_json(payload)
        costs.append(time.thread_time_ns() - t)
    return statistics.median(costs) / 1000.0


def print_wake_costs() -> None:
    """The same work back to back and after sleeps, the machine as it is and kept busy."""
    gaps = (0.0, 0.0005, 0.002, 0.02)
    print("the same work (5 envelopes validated), thread CPU after a sleep of "
          + ", ".join(f"{g * 1000:g} ms" for g in gaps) + " (medians):")
    for label in ("the machine as it is", "its cores kept busy"):
        with cores_kept_busy() if label != "the machine as it is" else contextlib.nullcontext():
            costs = [wake_cost_us(g, 2000 if g == 0 else 150) for g in gaps]
        print(f"  {label}: " + ", ".join(f"{c:.0f}" for c in costs) + " us")


def compare_busy_cores(runs: int, seconds: float, count: int) -> int:
    """Rounds of two runs, the machine as it is and its cores kept busy; medians, ratio."""
    print_wake_costs()
    pairs = []
    for k in range(1, runs + 1):
        idle = one_run(seconds, count)
        with cores_kept_busy():
            busy = one_run(seconds, count)
        pairs.append((idle, busy))
        print(f"round {k}: as it is CPU {idle[2]:.2f} %, p50 {idle[0]:.3f} ms | cores kept busy "
              f"CPU {busy[2]:.2f} %, p50 {busy[0]:.3f} ms", flush=True)
    med = statistics.median
    print(f"\ncompanion at 50 Hz with {count} neighbours, {runs} rounds of {seconds:.0f} s "
          f"(medians)")
    for label, i in (("the machine as it is", 0), ("its cores kept busy", 1)):
        print(f"  {label}: CPU {med(p[i][2] for p in pairs):.2f} % of one core, latency p50 "
              f"{med(p[i][0] for p in pairs):.3f} ms, p99 {med(p[i][1] for p in pairs):.3f} ms")
    print(f"  kept busy / as it is, median of the rounds: CPU "
          f"{med(p[1][2] / p[0][2] for p in pairs):.2f}, latency p50 "
          f"{med(p[1][0] / p[0][0] for p in pairs):.2f}")
    return 0


def parse_variant(spec: str) -> tuple[str, dict[str, str]]:
    """``'LABEL;KEY=VALUE;...'`` -> (label, environment)."""
    label, *assignments = spec.split(";")
    env = {}
    for a in assignments:
        key, sep, value = a.partition("=")
        if not sep:
            raise SystemExit(f"--variant {spec!r}: {a!r} is not KEY=VALUE")
        env[key] = value
    return label, env


def compare_variants(specs: list[str], runs: int, seconds: float, count: int) -> int:
    """Rounds of one run per variant, interleaved; medians, and differences to the first."""
    variants = [parse_variant(s) for s in specs]
    results: dict[str, list[tuple[float, float, float, int]]] = {v[0]: [] for v in variants}
    for k in range(1, runs + 1):
        for label, env in variants:
            r = one_run(seconds, count, env=env)
            results[label].append(r)
            print(f"round {k} {label}: CPU {r[2]:.2f} %, p50 {r[0]:.3f} ms, p99 {r[1]:.3f} ms",
                  flush=True)
    med = statistics.median
    first = variants[0][0]
    print(f"\ncompanion at 50 Hz with {count} neighbours, {runs} interleaved rounds of "
          f"{seconds:.0f} s per variant (medians)")
    for label, _ in variants:
        rs = results[label]
        diff = med(r[2] - b[2] for r, b in zip(rs, results[first], strict=True))
        print(f"  {label}: CPU {med(r[2] for r in rs):.2f} % of one core "
              f"(runs {', '.join(f'{r[2]:.1f}' for r in rs)}; vs {first} {diff:+.2f} points), "
              f"latency p50 {med(r[0] for r in rs):.3f} ms, p99 {med(r[1] for r in rs):.3f} ms")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--neighbours", type=int, default=NEIGHBOURS, choices=range(6))
    parser.add_argument("--detections", action="store_true",
                        help="compare detections off and on (interleaved pairs)")
    parser.add_argument("--variant", action="append", default=[], metavar="'LABEL;K=V;...'",
                        help="run each variant once per round, interleaved (repeatable)")
    parser.add_argument("--busy-cores", action="store_true",
                        help="each round: the machine as it is, then its cores kept busy")
    args = parser.parse_args()
    if args.busy_cores:
        return compare_busy_cores(args.runs, args.seconds, args.neighbours)
    if args.variant:
        return compare_variants(args.variant, args.runs, args.seconds, args.neighbours)
    if args.detections:
        return compare_detections(args.runs, args.seconds, args.neighbours)
    runs = [one_run(args.seconds, args.neighbours) for _ in range(args.runs)]
    for k, (p50, p99, cpu, _) in enumerate(runs, 1):
        print(f"run {k}: latency p50 {p50:.3f} ms, p99 {p99:.3f} ms; CPU {cpu:.2f} % of a core")
    p50 = statistics.median(r[0] for r in runs)
    p99 = statistics.median(r[1] for r in runs)
    cpu = statistics.median(r[2] for r in runs)
    print(f"\ncompanion at 50 Hz with {args.neighbours} neighbours, median of {args.runs} runs "
          f"of {args.seconds:.0f} s")
    print(f"  position received -> setpoint sent: p50 {p50:.3f} ms, p99 {p99:.3f} ms "
          f"(target p99 <= 5 ms: {'met' if p99 <= 5.0 else 'NOT met'})")
    print(f"  CPU of the companion process: {cpu:.2f} % of one core "
          f"(target <= 3 %: {'met' if cpu <= CPU_TARGET else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
