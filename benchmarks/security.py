"""What security costs (issue 10): the companion at 50 Hz and the whole demo, each run with
mutual TLS + the fleet's ACL + MAVLink 2 signing and without, side by side in one run.

    .venv/bin/python benchmarks/security.py [--runs 3] [--seconds 10] [--demo-runs 1]

1. One ``infoswarm companion`` process in formation at 50 Hz with five neighbours at 50 Hz
   and the target at 20 Hz (the scenario of ``benchmarks/companion.py``), plain and secure
   runs interleaved (plain, secure, plain, ...) so that the machine's load hits both alike:
   the companion's CPU (% of one core) and its position -> setpoint latency, medians.
   Target: secure - plain <= +1 percentage point of one core.
2. ``--demo-runs N`` (0: skip): the 6-UAV demo, ``infoswarm demo --insecure`` and the
   secured default, interleaved: time to converge, mean and worst slot error while
   tracking, the state intervals (p50, p99, share over 1.5 periods) and the companions' CPU.
   Target: the secured figures within the noise of the insecure ones.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

from rich.console import Console  # noqa: E402

from gcs.demo import DemoSettings  # noqa: E402
from gcs.demo_run import run_demo  # noqa: E402


def _companion_bench() -> object:
    spec = importlib.util.spec_from_file_location("bench_companion", HERE / "companion.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def companion_part(runs: int, seconds: float) -> None:
    bench = _companion_bench()
    results: dict[bool, list[tuple[float, float, float]]] = {False: [], True: []}
    for k in range(runs):
        for secure in (False, True):
            r = bench.one_run(seconds, secure=secure)  # type: ignore[attr-defined]
            results[secure].append(r)
            print(f"run {k + 1} {'secure' if secure else 'plain '}: latency p50 {r[0]:.3f} ms, "
                  f"p99 {r[1]:.3f} ms; CPU {r[2]:.2f} % of a core", flush=True)
    med = {s: [statistics.median(x[i] for x in results[s]) for i in range(3)] for s in results}
    print(f"\ncompanion at 50 Hz, 5 neighbours, median of {runs} interleaved runs of "
          f"{seconds:.0f} s each")
    print(f"{'':>8} {'p50 ms':>8} {'p99 ms':>8} {'CPU %':>8}")
    for s, name in ((False, "plain"), (True, "secure")):
        print(f"{name:>8} {med[s][0]:>8.3f} {med[s][1]:>8.3f} {med[s][2]:>8.2f}")
    delta = med[True][2] - med[False][2]
    pairs = [b[2] - a[2] for a, b in zip(results[False], results[True], strict=True)]
    paired = statistics.median(pairs)
    print(f"  TLS + ACL + signing, CPU: median of the pairs' differences {paired:+.2f}, "
          f"difference of the medians {delta:+.2f} percentage points of one core")
    print(f"  (pairs: {', '.join(f'{d:+.2f}' for d in pairs)}; target <= +1: "
          f"{'met' if paired <= 1.0 else 'NOT met'})", flush=True)


def signing_part(n: int = 20_000) -> None:
    """What MAVLink signing costs the companion per second at 50 Hz, from the cost per
    frame measured here (pymavlink's signing of what it sends; our verifier on what it
    receives) and the frame rates of the link."""
    import os
    import time

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink

    from companion.link.signing import LinkSigning
    from infoswarm.mavlink_signing import Signer, signing_timestamp

    key = bytes(range(32))

    def sender(signed: bool) -> mavlink.MAVLink:
        m = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
        if signed:
            LinkSigning(key).install(m)
        return m

    def setpoint() -> mavlink.MAVLink_message:
        return mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2503, 0, 0, 0, 1.0, 2.0, -0.5, 0, 0, 0, 0.3, 0)

    def per_frame(fn: object) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()  # type: ignore[operator]
        return (time.perf_counter() - t0) / n

    plain, signed = sender(False), sender(True)
    send = per_frame(lambda: setpoint().pack(signed)) - per_frame(lambda: setpoint().pack(plain))
    # receive: a vehicle's signed GLOBAL_POSITION_INT through a receiving MAVLink object
    vehicle = Signer(key)
    pos = mavlink.MAVLink_global_position_int_message(0, 473977420, 85455940, 490000,
                                                      2000, 10, 0, 0, 9000)
    unsigned = bytes(pos.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
    frames = [vehicle.sign(unsigned, pos.crc_extra, signing_timestamp(time.time()) + k)
              for k in range(n)]
    rx_plain, rx_signed = mavlink.MAVLink(None), mavlink.MAVLink(None)
    LinkSigning(key).install(rx_signed)
    it_p, it_s = iter([unsigned] * n), iter(frames)
    recv = (per_frame(lambda: rx_signed.parse_char(next(it_s)))
            - per_frame(lambda: rx_plain.parse_char(next(it_p))))
    rx_hz, tx_hz = 50 + 10 + 5 + 1 + 1, 50 + 1  # position, attitude, ext state, sys, hb
    pct = 100 * (recv * rx_hz + send * tx_hz)
    print(f"\nMAVLink signing, per frame: sign +{send * 1e6:.1f} us, verify "
          f"+{recv * 1e6:.1f} us (median machine load); at {tx_hz} frames/s out and "
          f"~{rx_hz}/s in: {pct:.3f} % of one core", flush=True)


def demo_part(runs: int, duration: float) -> None:
    quiet = Console(file=open("/dev/null", "w"), width=120)  # noqa: SIM115
    print(f"\n6-UAV demo, {duration:.0f} s tracking, {runs} interleaved run(s) each")
    print(f"{'':>8} {'ok':>3} {'conv s':>7} {'mean m':>7} {'worst m':>7} {'p50 ms':>7} "
          f"{'p99 ms':>7} {'late %':>7} {'comp cpu %':>10}  reasons")
    for _ in range(runs):
        for secure in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                r = run_demo(DemoSettings(uavs=6, duration_s=duration, secure=secure),
                             Path(tmp) / "demo", live=False, console=quiet)
            s = r.summary
            assert s is not None
            span = max(r.mission_s, 1e-9)
            comp = [v for k, v in r.child_cpu_s.items() if k.startswith("companion")]
            cpu = 100 * sum(comp) / len(comp) / span if comp else float("nan")

            def f(x: float | None, nd: int = 2) -> str:
                return "-" if x is None else f"{x:.{nd}f}"

            print(f"{'secure' if secure else 'plain':>8} {'yes' if r.ok else 'no':>3} "
                  f"{f(s.time_to_converge_s, 1):>7} {f(s.mean_tracking_error_m):>7} "
                  f"{f(s.worst_tracking_error_m):>7} {f(s.state_interval_p50_ms, 1):>7} "
                  f"{f(s.state_interval_p99_ms, 1):>7} {100 * (s.missed_ticks or 0.0):>7.2f} "
                  f"{cpu:>10.2f}  {'; '.join(r.reasons)}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="companion runs per mode (0: skip)")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--demo-runs", type=int, default=1, help="demo runs per mode (0: skip)")
    ap.add_argument("--duration", type=float, default=20.0, help="demo tracking seconds")
    args = ap.parse_args()
    signing_part()
    if args.runs:
        companion_part(args.runs, args.seconds)
    if args.demo_runs:
        demo_part(args.demo_runs, args.duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())
