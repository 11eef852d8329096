"""Benchmark: where the companion reads its detector's datagrams, the 50 Hz loop or a thread.

A child process runs a 50 Hz loop (as the companion's control loop) and takes a local
detector's 30 Hz camera datagrams (sent by this process) in one of three ways:

- ``none``:   the loop alone, no socket (the baseline);
- ``loop``:   the loop drains a non-blocking socket on each tick and parses what came
              (:class:`companion.sensing.source.UdpDetectionSource`, as the companion does);
- ``thread``: a thread blocks in ``recv`` and parses, handing measurements to the loop
              through a deque (what a reader thread would cost: a wake-up and a GIL
              hand-over per datagram).

It prints the child's CPU (user + system, /proc) per variant, as medians over interleaved
runs, and the extra over the baseline. Run::

    .venv/bin/python benchmarks/detection_drain.py [--runs 3] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

from companion.sensing.datagram import DetectorDatagram  # noqa: E402
from companion.sensing.source import UdpDetectionSource  # noqa: E402
from infoswarm.procstat import cpu_seconds  # noqa: E402
from protocol.detection_rules import DetectionLimits  # noqa: E402

VARIANTS = ("none", "loop", "thread")


def child(variant: str, port_file: Path, seconds: float) -> None:
    """The measured process: a 50 Hz loop taking detections as ``variant`` says."""
    got = 0
    pending: deque[DetectorDatagram] = deque()
    source = None
    if variant == "loop":
        source = UdpDetectionSource(0, DetectionLimits())
        port = source.port
    elif variant == "thread":
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]

        def reader() -> None:
            while True:
                try:
                    data = sock.recv(1025)
                except OSError:
                    return
                pending.append(DetectorDatagram.model_validate_json(data))

        threading.Thread(target=reader, daemon=True).start()
    else:
        port = 0
    port_file.write_text(str(port))
    next_at = time.monotonic()
    end = next_at + seconds + 2.0
    while next_at < end:
        next_at += 0.02
        time.sleep(max(0.0, next_at - time.monotonic()))
        if source is not None:
            got += len(source.poll())
        while pending:
            pending.popleft()
            got += 1
    print(got)


def run(variant: str, seconds: float) -> tuple[float, int]:
    port_file = Path(f"/tmp/detection-drain-{os.getpid()}-{variant}")
    port_file.unlink(missing_ok=True)
    proc = subprocess.Popen([sys.executable, __file__, "--child", variant, str(port_file),
                             str(seconds)], stdout=subprocess.PIPE, text=True)
    while not port_file.exists() or not port_file.read_text():
        time.sleep(0.01)
    port = int(port_file.read_text())
    port_file.unlink()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    time.sleep(1.0)
    cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
    next_at = t0
    while time.monotonic() - t0 < seconds:
        if port:
            d = {"v": 1, "exposure_unix": time.time(), "measurement": {
                "kind": "camera", "u_px": 600.0, "v_px": 350.0,
                "covariance": [[6.0, 0.0], [0.0, 6.0]]}}
            sock.sendto(json.dumps(d).encode(), ("127.0.0.1", port))
        next_at += 1.0 / 30.0
        time.sleep(max(0.0, next_at - time.monotonic()))
    cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0) * 100.0
    out, _ = proc.communicate(timeout=30)
    sock.close()
    return cpu, int(out.strip() or 0)


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], Path(sys.argv[3]), float(sys.argv[4]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    results: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for k in range(args.runs):
        for v in VARIANTS:
            cpu, got = run(v, args.seconds)
            results[v].append(cpu)
            print(f"run {k + 1} {v:>6}: CPU {cpu:.2f} % of a core, {got} datagrams taken")
    med = {v: statistics.median(r) for v, r in results.items()}
    print(f"\n50 Hz loop taking 30 Hz detector datagrams, median of {args.runs} interleaved "
          f"runs of {args.seconds:.0f} s")
    for v in VARIANTS:
        extra = f" (+{med[v] - med['none']:.2f} over the bare loop)" if v != "none" else ""
        print(f"  {v:>6}: {med[v]:.2f} % of one core{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
