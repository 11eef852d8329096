"""The whole demo at several swarm sizes: how long it takes, what it costs, whether every
50 Hz loop stays on time on this machine.

    .venv/bin/python benchmarks/demo.py [--sizes 6 12 24 48] [--duration 20]

For each size N it runs ``infoswarm demo`` with N mock vehicles and N companions (every UAV
in the plan: the greedy's stopping threshold is lowered so that all N fly) and prints the
mission's wall time, the ground service's CPU, the companions' mean CPU, and the loop
timing seen from the ground (intervals between each UAV's state messages, from the
formation phase on: median, p99, and the share over 1.5 control periods).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_run import run_demo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 12, 24, 48])
    ap.add_argument("--duration", type=float, default=20.0, help="tracking seconds")
    ap.add_argument("--formation-timeout", type=float, default=90.0)
    args = ap.parse_args()
    quiet = Console(file=open("/dev/null", "w"), width=120)  # noqa: SIM115
    print(f"{'N':>3} {'ok':>3} {'mission s':>9} {'conv s':>7} {'gcs cpu %':>9} "
          f"{'companion cpu %':>15} {'mock cpu %':>10} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'late %':>7}  reasons")
    for n in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            demo = DemoSettings(uavs=n, duration_s=args.duration)
            r = run_demo(demo, Path(tmp) / "demo", live=False, console=quiet, overrides=[
                "plan.allocation.threshold=-1000.0",
                f"phases.formation_timeout_s={args.formation_timeout}",
                "phases.connect_timeout_s=120.0",
            ])
        s = r.summary
        assert s is not None
        span = max(r.mission_s, 1e-9)
        comp = [v for k, v in r.child_cpu_s.items() if k.startswith("companion")]
        comp_pct = 100 * sum(comp) / len(comp) / span if comp else float("nan")
        mock_pct = 100 * r.child_cpu_s.get("mock", float("nan")) / span
        conv = "-" if s.time_to_converge_s is None else f"{s.time_to_converge_s:.1f}"
        p50 = s.state_interval_p50_ms or float("nan")
        p99 = s.state_interval_p99_ms or float("nan")
        late = 100 * (s.missed_ticks or 0.0)
        print(f"{n:>3} {'yes' if r.ok else 'no':>3} {r.mission_s:>9.1f} {conv:>7} "
              f"{100 * r.gcs_cpu_s / span:>9.1f} {comp_pct:>15.1f} {mock_pct:>10.1f} "
              f"{p50:>7.1f} {p99:>7.1f} {late:>7.2f}  {'; '.join(r.reasons)}", flush=True)


if __name__ == "__main__":
    main()
