"""What a host was doing when its UAVs went silent: the demo with every process sampled.

    .venv/bin/python benchmarks/stalls.py [--uavs 48] [--duration 20] [--runs 1]
        [--gap 0.5] [--insecure] [--keep DIR]

Runs ``infoswarm demo`` (as ``benchmarks/demo.py`` does) with every child process loading
``benchmarks/stalls_site/sitecustomize.py``: each samples its threads 20 times a second
(CPU run and time waited for a processor, ``/proc/self/task/*/schedstat``), a fleet host
counts its ticks and Zenoh puts, and takes its loop thread's Python stack when the loop has
not ticked for 0.3 s. The ground service (in this process) records when each UAV's state
arrived. Then, for every spell in which UAVs were not heard at the ground for ``--gap`` s
or more while flying, it prints which host they fly in, and over the spell: whether that
host's loop ticked and put (per second, against its normal rate), how its loop thread
and its other threads (Zenoh's) ran and waited, the same for every other process, and the
stack taken if the loop stood still. So a silence is told apart as a loop that did not
run (starved: waiting runnable; blocked: neither running nor waiting), a loop that ran but
whose puts did not arrive (Zenoh's threads, the router), or the ground not taking in;
``judged/tick`` is what the host's receive rules judged per tick of its companions (about
their neighbours, the picture and the target, normally), which says whether a slow tick
was catching up on a backlog. The sampling costs each process a few per cent of a core
(``stall-sampler`` in the thread groups) and each host a function call per tick, put and
message judged.
"""

from __future__ import annotations

import argparse
import bisect
import functools
import itertools
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_run import run_demo
from gcs.service import GroundService

SITE = Path(__file__).resolve().parent / "stalls_site"
sys.path.insert(0, str(SITE))
from stall_sampler import Sampler  # noqa: E402


@dataclass
class Process:
    """One process's samples: ``t`` times, cumulative ticks and puts, per thread (run, wait)."""
    name: str
    pid: int
    uavs: list[int]
    loop_tid: int | None
    names: dict[int, str]
    t: list[float]
    ticks: list[int]
    puts: list[int]
    judged: list[int]
    threads: list[dict[int, tuple[int, int]]]
    stalls: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def load(cls, data: dict[str, Any], name: str) -> Process:
        s = data["samples"]
        return cls(name, data["pid"], data["uavs"], data["loop_tid"],
                   {int(k): v for k, v in data["names"].items()},
                   [x[0] for x in s], [x[1] for x in s], [x[2] for x in s], [x[4] for x in s],
                   [{tid: (run, wait) for tid, run, wait in x[3]} for x in s], data["stalls"])

    def _at(self, t: float) -> int:
        """The index of the last sample at or before ``t`` (0 if none)."""
        return max(bisect.bisect_right(self.t, t) - 1, 0)

    def window(self, a: float, b: float) -> dict[str, float]:
        """Over [a, b]: ticks and puts per second, and per thread group run and wait (% of
        the window's wall time)."""
        i, j = self._at(a), self._at(b)
        span = max(self.t[j] - self.t[i], 1e-9)
        out = {"span": span, "ticks/s": (self.ticks[j] - self.ticks[i]) / span,
               "puts/s": (self.puts[j] - self.puts[i]) / span,
               "judged/tick": ((self.judged[j] - self.judged[i])
                               / max(self.ticks[j] - self.ticks[i], 1))}
        for tid, (run1, wait1) in self.threads[j].items():
            run0, wait0 = self.threads[i].get(tid, (run1, wait1))
            group = "loop" if tid == self.loop_tid else self.names.get(tid, "?")
            out[f"{group} run"] = out.get(f"{group} run", 0.0) + (run1 - run0) / 1e9 / span
            out[f"{group} wait"] = out.get(f"{group} wait", 0.0) + (wait1 - wait0) / 1e9 / span
        return out

    def normal(self) -> dict[str, float]:
        """:meth:`window` over the middle half of the run."""
        n = len(self.t)
        return self.window(self.t[n // 4], self.t[3 * n // 4]) if n > 4 else {}


def process_name(argv: list[str]) -> str:
    for word in ("companions", "companion", "mock", "router"):
        if word in argv:
            return word
    return Path(argv[0]).name if argv else "?"


def silences(arrivals: dict[int, list[float]], gap: float) -> list[tuple[float, float, int]]:
    """Each UAV's spells of at least ``gap`` s between two of its states: (start, end, uav)."""
    out = []
    for uav, ts in arrivals.items():
        out += [(a, b, uav) for a, b in itertools.pairwise(ts) if b - a >= gap]
    return sorted(out)


def merged(spells: list[tuple[float, float, int]]) -> list[tuple[float, float, set[int]]]:
    """Overlapping spells merged: (start, end, the UAVs silent in it)."""
    out: list[tuple[float, float, set[int]]] = []
    for a, b, uav in spells:
        if out and a <= out[-1][1]:
            a0, b0, uavs = out[-1]
            out[-1] = (a0, max(b0, b), uavs | {uav})
        else:
            out.append((a, b, {uav}))
    return out


def _groups(w: dict[str, float]) -> str:
    runs = {k[:-4]: v for k, v in w.items() if k.endswith(" run")}  # thread group: run
    parts = [f"{g} {100 * runs[g]:.0f}/{100 * w[g + ' wait']:.0f}"
             for g in sorted(runs, key=lambda g: -(runs[g] + w[g + " wait"]))
             if runs[g] + w[g + " wait"] >= 0.02]
    return ", ".join(parts) or "idle"


def report(procs: list[Process], arrivals: dict[int, list[float]], gap: float,
           t0: float) -> list[str]:
    host_of = {u: p for p in procs for u in p.uavs}
    lines = [f"{len(procs)} processes sampled; hosts: "
             + "; ".join(f"{p.name} pid {p.pid} UAVs {min(p.uavs)}-{max(p.uavs)}"
                         for p in procs if p.uavs)]
    spells = merged(silences(arrivals, gap))
    lines.append(f"{len(spells)} spells with a UAV unheard at the ground for >= {gap} s "
                 "(run/wait: % of the spell's wall time, per thread group)")
    for a, b, uavs in spells:
        by_host: dict[str, list[int]] = defaultdict(list)
        for u in sorted(uavs):
            p = host_of.get(u)
            by_host[f"pid {p.pid}" if p else "?"].append(u)
        heard = sum(1 for ts in arrivals.values() if any(a < t < b for t in ts))
        lines.append(f"\n{a - t0:7.1f}-{b - t0:.1f} s ({b - a:.2f} s): {len(uavs)} unheard ("
                     + "; ".join(f"{h}: {len(us)}" for h, us in by_host.items())
                     + f"), {heard} of {len(arrivals)} UAVs heard in it")
        for p in procs:
            w = p.window(a, b)
            head = f"  {p.name:<10} pid {p.pid:<7}"
            if p.uavs:
                n = p.normal()
                silent = sum(1 for u in uavs if host_of.get(u) is p)
                head += (f" {silent:>2} of its {len(p.uavs)} unheard; ticks {w['ticks/s']:.0f}"
                         f"/s (normal {n.get('ticks/s', 0):.0f}), puts {w['puts/s']:.0f}/s "
                         f"({n.get('puts/s', 0):.0f}), judged {w['judged/tick']:.1f}/tick "
                         f"({n.get('judged/tick', 0):.1f});")
            lines.append(f"{head} {_groups(w)}")
            for s in p.stalls:
                if a - 1.0 <= s["t"] <= b + 0.5:
                    lines.append(f"    loop still {s['since_tick']:.2f} s at {s['t'] - t0:.1f} s,"
                                 f" state {s['state']} ({s['wchan'] or '-'}): "
                                 + " <- ".join(reversed(s["stack"][-5:])))
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=48)
    ap.add_argument("--duration", type=float, default=20.0, help="tracking seconds")
    ap.add_argument("--formation-timeout", type=float, default=60.0)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--gap", type=float, default=0.5, help="s without a UAV's state")
    ap.add_argument("--insecure", action="store_true")
    ap.add_argument("--keep", type=Path, help="keep each run's output and samples here")
    a = ap.parse_args()
    arrivals: dict[int, list[float]] = defaultdict(list)
    on_state = GroundService._on_state

    @functools.wraps(on_state)
    def recorded(service: GroundService, msg: Any) -> None:
        arrivals[msg.body.uav_id].append(time.monotonic())
        on_state(service, msg)

    GroundService._on_state = recorded  # type: ignore[method-assign,assignment]
    os.environ["PYTHONPATH"] = os.pathsep.join(  # the children inherit it (and STALLS_OUT)
        [str(SITE), *filter(None, [os.environ.get("PYTHONPATH")])])
    for run in range(a.runs):
        arrivals.clear()
        with tempfile.TemporaryDirectory() as tmp:
            root = (a.keep / f"run{run + 1}") if a.keep else Path(tmp)
            samples = root / "samples"
            samples.mkdir(parents=True, exist_ok=True)
            os.environ["STALLS_OUT"] = str(samples)
            ground = Sampler(samples)
            ground.start(at_exit=False)
            t0 = time.monotonic()
            r = run_demo(DemoSettings(uavs=a.uavs, duration_s=a.duration,
                                      secure=not a.insecure),
                         root / "demo", live=False,
                         console=Console(file=open(os.devnull, "w")),  # noqa: SIM115
                         overrides=["plan.allocation.threshold=-1000.0",
                                    f"phases.formation_timeout_s={a.formation_timeout}",
                                    "phases.connect_timeout_s=120.0"])
            ground.stop()
            procs = []
            for f in sorted(samples.glob("*.json")):
                data = json.loads(f.read_text())
                name = "ground" if data["pid"] == os.getpid() else process_name(data["argv"])
                if data["samples"]:
                    procs.append(Process.load(data, name))
            if a.keep:
                (root / "arrivals.json").write_text(json.dumps(arrivals))
        print(f"\nrun {run + 1}: {a.uavs} UAVs, "
              f"{'success' if r.ok else 'failed: ' + '; '.join(r.reasons)}")
        print("\n".join(report(procs, arrivals, a.gap, t0)))


if __name__ == "__main__":
    main()
