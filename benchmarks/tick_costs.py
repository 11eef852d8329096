"""Where a hosted companion's tick goes: each step's CPU per call, in the whole demo.

    .venv/bin/python benchmarks/tick_costs.py [--uavs 48] [--duration 20] [--insecure]

Runs ``infoswarm demo`` (as ``benchmarks/demo.py`` does) with every child process loading
``benchmarks/tick_costs_site/sitecustomize.py``, which wraps the companion daemon's steps
with ``time.thread_time``; then prints, for the first companion process, each step's calls
per tick, CPU per call and CPU per tick (us), over the whole mission (take-off and landing
included). Thread CPU, not samples: on a machine whose cores are full a sampling profiler
(py-spy) counts a thread that waits for a core as busy, and at 48 UAVs it put 29 % of a
host's samples in Zenoh's put, which costs an eighth of the tick (docs/companion.md, "Where
a hosted companion's tick goes"). The wrapping costs about 1 us a call, so the tick's total
is a little high; compare runs of one script, not with ``benchmarks/demo.py``'s CPU.
"""

from __future__ import annotations

import argparse
import json
import os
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

SITE = Path(__file__).resolve().parent / "tick_costs_site"


def table(costs: dict[str, list[float]]) -> list[str]:
    ticks = costs["Companion.step"][0]
    rows = sorted(((n, c, t) for n, (c, t) in costs.items() if c), key=lambda r: -r[2])
    out = [f"{'step':<40} {'calls/tick':>10} {'us/call':>8} {'us/tick':>8}"]
    out += [f"{n:<40} {c / ticks:>10.2f} {1e6 * t / c:>8.1f} {1e6 * t / ticks:>8.1f}"
            for n, c, t in rows]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=48)
    ap.add_argument("--duration", type=float, default=20.0, help="tracking seconds")
    ap.add_argument("--formation-timeout", type=float, default=60.0)
    ap.add_argument("--insecure", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        costs_dir = Path(tmp) / "costs"
        costs_dir.mkdir()
        os.environ["TICK_COSTS_OUT"] = str(costs_dir)  # the children inherit both
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [str(SITE), *filter(None, [os.environ.get("PYTHONPATH")])])
        r = run_demo(DemoSettings(uavs=a.uavs, duration_s=a.duration, secure=not a.insecure),
                     Path(tmp) / "demo", live=False,
                     console=Console(file=open(os.devnull, "w")),  # noqa: SIM115
                     overrides=["plan.allocation.threshold=-1000.0",
                                f"phases.formation_timeout_s={a.formation_timeout}",
                                "phases.connect_timeout_s=120.0"])
        hosts = []
        for f in sorted(costs_dir.glob("*.json")):
            costs = json.loads(f.read_text())
            if costs.get("Companion.step", [0])[0]:
                hosts.append(costs)
    print(f"{a.uavs} UAVs, {'ok' if r.ok else 'failed: ' + '; '.join(r.reasons)}")
    if not hosts:
        raise SystemExit("no companion process wrote its costs")
    first = hosts[0]
    print(f"one companion process of {len(hosts)}: {int(first['Companion.step'][0])} ticks "
          "of its companions, from start to landing")
    print("\n".join(table(first)))


if __name__ == "__main__":
    main()
