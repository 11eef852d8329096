"""Benchmark: one ``infoswarm mock`` process hosting many vehicles under a companion-like load.

The mock runs as its own process (``python -m infoswarm.cli mock --count N``); this script
is the load generator: one UDP socket per vehicle on port P+i (where vehicle i sends), it
arms every vehicle, takes it off, enters offboard and streams 50 Hz velocity setpoints,
while it timestamps every LOCAL_POSITION_NED (50 Hz telemetry) that arrives.

It prints, per run and as medians over the runs:
- the mock's CPU use (user + system, from /proc) as a share of one core, and per vehicle;
- the telemetry jitter: |inter-arrival - 20 ms| of LOCAL_POSITION_NED per vehicle, p50/p99;
- how many vehicles were still in OFFBOARD at the end (all should be).

Usage: ``.venv/bin/python benchmarks/mock.py [--count 50] [--seconds 20] [--runs 3]``

With ``--sensors`` each run is a pair, interleaved: the mock without sensors, then with a
simulated sensor on every vehicle (``infoswarm mock --sensors``; one LiDAR per six vehicles,
the demo's mix), the target's truth published on a Zenoh router in this process (moving
with the vehicles, 8 m ahead of them, so that every sensor sees it: the homes in a square
0.5 m apart on flat ground, each vehicle within its camera's 15 m and 50 degrees) and each
vehicle's detections received here on its UDP port; it prints the CPU of both, the
detections per second and how many vehicles sent any, and the jitter of both.
"""

from __future__ import annotations

import argparse
import math
import os
import selectors
import socket
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

# benchmarks/protocol.py is named like the package: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from infoswarm.procstat import cpu_seconds  # noqa: E402
from sim_bridge.mock.fleet import free_port_block  # noqa: E402

LOCAL_POSITION_NED = 32
HEARTBEAT = 0
OFFBOARD_CUSTOM_MODE = 0x00060000
VELOCITY_MASK = 0b0000_1001_1100_0111


def _msgids(datagram: bytes) -> list[tuple[int, int, int]]:
    """(msgid, start, end) of each MAVLink 2 frame in a datagram: a header walk, no CRC."""
    out = []
    i = 0
    while i + 10 <= len(datagram) and datagram[i] == 0xFD:
        plen, flags = datagram[i + 1], datagram[i + 2]
        msgid = datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16
        end = i + 12 + plen + (13 if flags & 1 else 0)
        out.append((msgid, i, end))
        i = end
    return out


@dataclass
class RunResult:
    cpu_core_share: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    samples: int
    in_offboard: int
    setpoints_sent: int
    mock_report: str
    detections_per_s: float = 0.0
    vehicles_seeing: int = 0


HOME_SPACING_M = 0.5  # the mock's home_spacing_m with sensors: a square the target fills


def homes_per_row(count: int) -> int:
    """Homes per row of the square the vehicles start in (with sensors)."""
    return math.ceil(math.sqrt(count))


class _Truth:
    """A Zenoh router and the target's truth on it, 8 m north of the front row of the
    vehicles' square, moving north at the vehicles' 0.5 m/s once they stream (``start``)."""

    def __init__(self, count: int) -> None:
        from protocol.keys import SIM, MissionKeys
        from protocol.messages import TargetEstimate
        from protocol.testing import LoopbackNet
        from protocol.transport import Qos
        from protocol.zenoh_settings import ZenohMode, ZenohSettings

        self.net = LoopbackNet(MissionKeys("bench"))
        self.net.listener(None, mode=ZenohMode.ROUTER)
        sim = self.net.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(self.net.endpoint,)),
                            SIM)
        self.endpoint = self.net.endpoint
        pub = sim.publisher(sim.keys.sim_truth, TargetEstimate, Qos.CONTROL)
        self.moving_since: float | None = None
        self._stop = threading.Event()
        x = (homes_per_row(count) - 1) * HOME_SPACING_M / 2.0  # the front row's middle

        def loop() -> None:
            while not self._stop.wait(0.05):
                now = time.time()
                moved = 0.0 if self.moving_since is None else 0.5 * (now - self.moving_since)
                v = 0.0 if self.moving_since is None else 0.5
                pub.put(TargetEstimate(position=(x, 8.0 + moved, 3.5), velocity=(0.0, v, 0.0),
                                       stamp=now))

        self._thread = threading.Thread(target=loop, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.net.close_all()


def run_once(count: int, seconds: float, rate: float, sensors: bool = False) -> RunResult:
    base = free_port_block(count)
    socks = []
    for i in range(count):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind(("127.0.0.1", base + i))
        s.setblocking(False)
        socks.append(s)
    cmd = [sys.executable, "-m", "infoswarm.cli", "mock", "--count", str(count)]
    cmd += ["--base-port", str(base)]
    truth = _Truth(count) if sensors else None
    detections: list[socket.socket] = []
    if truth is not None:
        dbase = free_port_block(count)
        for i in range(count):
            d = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            d.bind(("127.0.0.1", dbase + i))
            d.setblocking(False)
            detections.append(d)
        kinds = ["lidar" if i < max(1, count // 6) else "camera" for i in range(count)]
        cmd += ["--sensors", ",".join(kinds), "--detection-base-port", str(dbase),
                "--zenoh-connect", truth.endpoint, "--mission", "bench",
                "--set", f"home_spacing_m={HOME_SPACING_M}", "--set", "home_alt_step_m=0.0",
                "--set", f"home_per_row={homes_per_row(count)}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sel = selectors.DefaultSelector()
    for i, s in enumerate(socks):
        sel.register(s, selectors.EVENT_READ, i)
    for i, d in enumerate(detections):
        sel.register(d, selectors.EVENT_READ, -1 - i)
    detected = 0
    seeing: set[int] = set()  # vehicles whose sensor sent a detection
    vehicle_addr: list[tuple[str, int] | None] = [None] * count
    mavs = [mavlink.MAVLink(None, srcSystem=245, srcComponent=190) for _ in range(count)]
    setpoint = [
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, i + 1, 1, 1, VELOCITY_MASK, 0, 0, 0, 0.5, 0.0, 0.0, 0, 0, 0, 0.0, 0
        ).pack(mavs[i])
        for i in range(count)
    ]

    def command(i: int, cmd_id: int, *params: float) -> bytes:
        p = [*params, *([0.0] * (7 - len(params)))]
        raw: bytes = mavlink.MAVLink_command_long_message(i + 1, 1, cmd_id, 0, *p).pack(mavs[i])
        return raw

    arrivals: list[list[float]] = [[] for _ in range(count)]
    modes = [0] * count
    sent = 0
    try:
        t_start = time.monotonic()
        phase_times = {"arm": 1.0, "takeoff": 1.5, "stream": 6.0, "offboard": 6.5}
        done: set[str] = set()
        measure_from = phase_times["offboard"] + 2.0
        t_end = measure_from + seconds
        next_sp = t_start
        cpu0 = None
        period = 1.0 / rate
        while True:
            now = time.monotonic()
            el = now - t_start
            if el >= t_end:
                break
            if cpu0 is None and el >= measure_from:
                cpu0, wall0 = cpu_seconds(proc.pid), now
                detected = 0
            for phase, at in phase_times.items():
                if phase not in done and el >= at:
                    done.add(phase)
                    for i in range(count):
                        addr = vehicle_addr[i]
                        if addr is None:
                            continue
                        if phase == "arm":
                            socks[i].sendto(command(i, 400, 1), addr)
                        elif phase == "takeoff":
                            socks[i].sendto(command(i, 22, *([math.nan] * 7)), addr)
                        elif phase == "offboard":
                            socks[i].sendto(command(i, 176, 1, 6, 0), addr)
            if truth is not None and truth.moving_since is None and el >= phase_times["stream"]:
                truth.moving_since = time.time()
            if el >= phase_times["stream"] and now >= next_sp:
                for i in range(count):
                    addr = vehicle_addr[i]
                    if addr is not None:
                        socks[i].sendto(setpoint[i], addr)
                        sent += 1
                next_sp += period
                if next_sp < now:
                    next_sp = now + period
            timeout = max(0.0, min(next_sp, t_start + t_end) - time.monotonic())
            for key, _ in sel.select(timeout):
                i = key.data
                if i < 0:  # a detection, as the vehicle's companion would receive it
                    while True:
                        try:
                            detections[-1 - i].recv(2048)
                        except BlockingIOError:
                            break
                        detected += 1
                        seeing.add(-1 - i)
                    continue
                while True:
                    try:
                        data, addr = socks[i].recvfrom(65535)
                    except BlockingIOError:
                        break
                    stamp = time.monotonic()
                    vehicle_addr[i] = addr
                    for msgid, a, _ in _msgids(data):
                        if msgid == LOCAL_POSITION_NED and stamp - t_start >= measure_from:
                            arrivals[i].append(stamp)
                        elif msgid == HEARTBEAT:
                            modes[i] = int.from_bytes(data[a + 10 : a + 14], "little")
        cpu1, wall1 = cpu_seconds(proc.pid), time.monotonic()
    finally:
        proc.terminate()
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        sel.close()
        for s in socks + detections:
            s.close()
        if truth is not None:
            truth.close()
    assert cpu0 is not None
    lines = out.strip().splitlines()
    mock_report = "\n     mock: ".join(lines[-3 if sensors else -2:]) or "(no report)"
    jitter = np.concatenate(
        [np.abs(np.diff(np.array(a)) - 1.0 / 50.0) for a in arrivals if len(a) > 1]
    )
    return RunResult(
        cpu_core_share=(cpu1 - cpu0) / (wall1 - wall0),
        jitter_p50_ms=float(np.percentile(jitter, 50) * 1e3),
        jitter_p99_ms=float(np.percentile(jitter, 99) * 1e3),
        jitter_max_ms=float(jitter.max() * 1e3),
        samples=int(jitter.size),
        in_offboard=sum(m == OFFBOARD_CUSTOM_MODE for m in modes),
        setpoints_sent=sent,
        mock_report=mock_report,
        detections_per_s=detected / (wall1 - wall0),
        vehicles_seeing=len(seeing),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--rate", type=float, default=50.0, help="setpoint rate, Hz")
    parser.add_argument("--sensors", action="store_true",
                        help="pairs of runs: without and with simulated sensors")
    args = parser.parse_args()
    if args.sensors:
        return compare_sensors(args.count, args.seconds, args.runs, args.rate)
    print(
        f"mock benchmark: {args.count} vehicles, 50 Hz telemetry, {args.rate:g} Hz setpoints, "
        f"{args.seconds:g} s measured, {args.runs} run(s), {os.cpu_count()} cores"
    )
    head = f"{'run':>4} {'CPU % core':>10} {'% / vehicle':>11} {'jitter p50':>10} "
    head += f"{'p99 ms':>7} {'max ms':>7} {'samples':>8} {'offboard':>9}"
    print(head)
    results = []
    for r in range(args.runs):
        res = run_once(args.count, args.seconds, args.rate)
        results.append(res)
        print(
            f"{r + 1:>4} {100 * res.cpu_core_share:>10.1f} "
            f"{100 * res.cpu_core_share / args.count:>11.2f} {res.jitter_p50_ms:>10.2f} "
            f"{res.jitter_p99_ms:>7.2f} {res.jitter_max_ms:>7.1f} {res.samples:>8} "
            f"{res.in_offboard:>4}/{args.count}"
        )
        print(f"     mock: {res.mock_report}")
    med = statistics.median
    cpu = med(r.cpu_core_share for r in results)
    print(
        f"{'med':>4} {100 * cpu:>10.1f} {100 * cpu / args.count:>11.2f} "
        f"{med(r.jitter_p50_ms for r in results):>10.2f} "
        f"{med(r.jitter_p99_ms for r in results):>7.2f} "
        f"{med(r.jitter_max_ms for r in results):>7.1f}"
    )
    print(
        f"target: at most one core busy -> {'met' if cpu < 1.0 else 'NOT met'} "
        f"({100 * cpu:.0f} % of one core for {args.count} vehicles)"
    )
    return 0


def compare_sensors(count: int, seconds: float, runs: int, rate: float) -> int:
    print(f"mock benchmark: {count} vehicles without and with simulated sensors, "
          f"{seconds:g} s measured, {runs} interleaved pair(s), {os.cpu_count()} cores")
    pairs = []
    for k in range(runs):
        off, on = run_once(count, seconds, rate), run_once(count, seconds, rate, sensors=True)
        pairs.append((off, on))
        print(f"pair {k + 1}: off CPU {100 * off.cpu_core_share:.1f} %, jitter p99 "
              f"{off.jitter_p99_ms:.2f} ms | on CPU {100 * on.cpu_core_share:.1f} %, jitter p99 "
              f"{on.jitter_p99_ms:.2f} ms, {on.detections_per_s:.0f} detections/s from "
              f"{on.vehicles_seeing}/{count} vehicles, offboard {on.in_offboard}/{count}")
        print(f"     mock: {on.mock_report}")
    med = statistics.median
    off_cpu = med(p[0].cpu_core_share for p in pairs)
    on_cpu = med(p[1].cpu_core_share for p in pairs)
    diff = med(p[1].cpu_core_share - p[0].cpu_core_share for p in pairs)
    print(f"median: CPU off {100 * off_cpu:.1f} %, on {100 * on_cpu:.1f} % of one core "
          f"(difference of pairs {100 * diff:+.1f}"
          f" points); jitter p99 off {med(p[0].jitter_p99_ms for p in pairs):.2f} ms, "
          f"on {med(p[1].jitter_p99_ms for p in pairs):.2f} ms; "
          f"{med(p[1].detections_per_s for p in pairs):.0f} detections/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
