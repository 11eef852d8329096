"""The whole demo at several swarm sizes: how long it takes, what it costs, whether every
50 Hz loop stays on time on this machine.

    .venv/bin/python benchmarks/demo.py [--sizes 6 12 24 48] [--duration 20] [--routers 2]
        [--insecure]

For each size N it runs ``infoswarm demo`` with N mock vehicles and N companions (every UAV
in the plan: the greedy's stopping threshold is lowered so that all N fly) and prints the
mission's wall time, the ground service's CPU, the companions' mean CPU, and the loop
timing seen from the ground (intervals between each UAV's state messages, from the
formation phase on: median, p99, and the share over 1.5 control periods), the states a
second the median UAV sent while tracking (``track Hz``: its loop's rate, 50 when on time;
a slow loop sends fewer intervals, so the late share from the formation on, landing
included, weighs the slow phases less than the time they took), and the
messages a companion takes in per second from the other UAVs (its graph neighbours'
states and the swarm picture: the ``intake.*`` counters of its status, from the
formation phase on, mean over the companions), and the share of those sent to them that
they missed (lost on the way: sequence numbers skipped), and the share of the states
sent to the ground that it missed (``gcs miss %``, :meth:`GroundService.intake`), and
the share of the detections taken in while tracking that came later than the fusion's
reorder window and were dropped (``det late %``, the summary's). Where companions share
a host process, a second line gives the late share by a companion's place in its host's
round (the k-th of every host, which its loop ticks k-th). ``--companion-nice 10
none`` flies each size with the companions at nice 10 and at the demo's own, side by side.
``--routers K`` splits the fleet over K linked Zenoh routers (the companion processes
spread over them, at least one each; the ground service and the mock vehicles on the
first); secured unless ``--insecure``. Each row also has the target's RMSE over the plan's
predicted sigma (``rmse x``; the verdict's bar is 1.5). ``--runs K`` flies every
configuration K times, interleaved, and then says for each how many runs succeeded and the
spread of its late intervals, late detections and RMSE: a verdict near the machine's edge
(48 UAVs on two cores) moves from hour to hour, and one run says little.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_hosts import companion_groups
from gcs.demo_run import run_demo
from gcs.missionlog import LogKind, read_log
from gcs.summary import collect, late_intervals, missed_share, state_intervals


def intake_per_s(log: Path, since: float | None) -> tuple[float, float]:
    """Mean over the UAVs of (states + pictures taken in) per second, between the first
    status at or after ``since`` and the last; and the share (%) of the messages sent to
    them in that time that they missed (``intake.missed``: lost on the way)."""
    first: dict[int, tuple[float, int, int]] = {}
    last: dict[int, tuple[float, int, int]] = {}
    for rec in read_log(log):
        if rec.kind is not LogKind.STATUS or (since is not None and rec.t < since):
            continue
        c = rec.body.get("counters", {})
        n = int(c.get("intake.states", 0)) + int(c.get("intake.pictures", 0))
        uav = int(rec.body["uav_id"])
        first.setdefault(uav, (rec.t, n, int(c.get("intake.missed", 0))))
        last[uav] = (rec.t, n, int(c.get("intake.missed", 0)))
    spans = [u for u in first if last[u][0] - first[u][0] > 1.0]
    if not spans:
        return float("nan"), float("nan")
    rates = [(last[u][1] - first[u][1]) / (last[u][0] - first[u][0]) for u in spans]
    taken = sum(last[u][1] - first[u][1] for u in spans)
    missed = sum(last[u][2] - first[u][2] for u in spans)
    return sum(rates) / len(rates), 100 * missed / max(taken + missed, 1)


def late_by_place(log: Path, groups: list[list[int]]) -> list[float]:
    """The share (%) of state intervals over 1.5 periods, from the formation phase on, of
    the companions at each place in their host's round (place k: the k-th UAV of every
    host, which its host's loop ticks k-th); empty when every companion has its own
    process."""
    if max(len(g) for g in groups) < 2:
        return []
    gaps = state_intervals(collect(read_log(log)))
    over = [0] * max(len(g) for g in groups)
    seen = [0] * len(over)
    for group in groups:
        for k, uav in enumerate(group):
            d = gaps.get(uav)
            if d is not None:
                over[k] += int(late_intervals(d).sum())
                seen[k] += d.size
    return [100 * a / b if b else float("nan") for a, b in zip(over, seen, strict=True)]


def _places(shares: list[float]) -> str:
    return " ".join(f"{v:.1f}" for v in shares)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 12, 24, 48])
    ap.add_argument("--duration", type=float, default=20.0, help="tracking seconds")
    ap.add_argument("--formation-timeout", type=float, default=90.0)
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep each run's output under KEEP/<N>-r<routers>[-n<nice>][-k<run>] "
                    "(default: a temporary folder)")
    ap.add_argument("--runs", type=int, default=1,
                    help="fly each configuration this many times, the configurations "
                    "interleaved run after run, then print each one's successes and spreads")
    ap.add_argument("--per-process", type=int, default=None,
                    help="companions per process (default: the demo's choice by size)")
    ap.add_argument("--routers", type=int, nargs="+", default=[1],
                    help="linked Zenoh routers the fleet is split over (default 1); several "
                    "values: each size flown with each, side by side")
    ap.add_argument("--insecure", action="store_true",
                    help="no TLS, ACL or MAVLink signing (default: secured, as the demo)")
    ap.add_argument("--exposure-log", action="store_true",
                    help="the mock writes each exposure's true pose (with --keep: "
                    "KEEP/<N>/demo/exposures.csv, for benchmarks/residuals.py --exposures)")
    ap.add_argument("--world-priority", default="demo", metavar="NICE|none",
                    help="the mock's nice value (default: the demo's, "
                    f"{DemoSettings().world_priority}; none: the demo's own)")
    ap.add_argument("--companion-nice", nargs="+", default=["demo"], metavar="NICE|none",
                    help="the companion processes' nice value (default: the demo's, "
                    f"{DemoSettings().companion_nice}; none: the demo's own); several: each "
                    "size flown with each, side by side")
    args = ap.parse_args()
    if args.runs < 1:
        ap.error(f"--runs {args.runs}: must be at least 1")
    if args.keep is not None and args.keep.exists() and not args.keep.is_dir():
        ap.error(f"--keep {args.keep}: exists and is not a folder")
    tree = Path(os.environ.get("PYTHONPATH", "").split(os.pathsep)[0] or ".").resolve()
    if os.environ.get("PYTHONPATH") and tree.is_dir() and tree != Path.cwd().resolve():
        # the demo's children run ``python -m``, which puts the working directory before
        # PYTHONPATH: from another checkout they would fly its code, not this variant's
        if args.keep is not None:
            args.keep = args.keep.resolve()
        os.chdir(tree)
        print(f"children start in {tree} (PYTHONPATH), so that they run its code")
    nices = [{} if v == "demo" else {"companion_nice": None if v == "none" else int(v)}
             for v in args.companion_nice]
    world = {} if args.world_priority == "demo" else {
        "world_priority": None if args.world_priority == "none" else int(args.world_priority)}
    print("insecure" if args.insecure else "secured")
    quiet = Console(file=open("/dev/null", "w"), width=120)  # noqa: SIM115
    print(f"{'N':>3} {'rtr':>3} {'nice':>4} {'ok':>3} {'mission s':>9} {'conv s':>7} "
          f"{'gcs cpu %':>9} {'companion cpu %':>15} {'mock cpu %':>10} {'p50 ms':>7} "
          f"{'p99 ms':>7} {'late %':>7} {'track Hz':>8} {'intake/s':>8} {'missed %':>8} "
          f"{'gcs miss %':>10} {'det late %':>10} {'rmse x':>6} {'procs':>5}  reasons")
    configs = [(n, k, v) for n in args.sizes for k in args.routers for v in nices]
    flown: dict[tuple[int, int, str], list[Flown]] = {}
    for run in range(1, args.runs + 1):  # the configurations interleaved, run after run
        for n, routers, nice in configs:
            demo = DemoSettings(uavs=n, duration_s=args.duration,
                                companions_per_process=args.per_process,
                                routers=routers, secure=not args.insecure,
                                exposure_log=args.exposure_log, **world, **nice)
            label = "-" if demo.companion_nice is None else str(demo.companion_nice)
            name = f"{n}-r{routers}" + ("" if len(nices) == 1 else f"-n{label}") + (
                "" if args.runs == 1 else f"-k{run}")
            f = fly(demo, args, quiet, None if args.keep is None else args.keep / name)
            flown.setdefault((n, routers, label), []).append(f)
            print(f"{n:>3} {routers:>3} {label:>4} {f.row}", flush=True)
            if f.by_place:
                print(f"    late % by place in a host's round: {_places(f.by_place)}",
                      flush=True)
    if args.runs > 1:
        print(f"over {args.runs} runs of each:")
        for (n, routers, label), fs in flown.items():
            ok = sum(f.ok for f in fs)
            print(f"{n:>3} {routers:>3} {label:>4}  {ok} of {len(fs)} succeeded; late "
                  f"{_spread([f.late for f in fs], '%')}; detections late "
                  f"{_spread([f.det_late for f in fs], '%')}; RMSE / predicted "
                  f"{_spread([f.rmse_x for f in fs], 'x')}")
            if fs[0].by_place:
                median = [statistics.median(p) for p in zip(*(f.by_place for f in fs),
                                                            strict=True)]
                print(f"    late % by place in a host's round, median: {_places(median)}")


@dataclass(frozen=True)
class Flown:
    """One run's figures: its printed row, and those the spreads over runs are of."""

    row: str
    ok: bool
    late: float  # % of the state intervals over 1.5 periods
    det_late: float  # % of the detections too late to fuse (nan: no fusion record)
    rmse_x: float  # target RMSE over the plan's prediction (nan: no track)
    by_place: list[float]  # late %, by place in a host's round (late_by_place)


def _spread(values: list[float], unit: str) -> str:
    """``1.38-2.01x (median 1.84)``; ``-`` without a value."""
    v = sorted(x for x in values if not math.isnan(x))
    if not v:
        return "-"
    digits = 2 if unit == "x" else 1
    return (f"{v[0]:.{digits}f}-{v[-1]:.{digits}f}{unit} "
            f"(median {statistics.median(v):.{digits}f})")


def fly(demo: DemoSettings, args: argparse.Namespace, quiet: Console,
        keep: Path | None) -> Flown:
    """One demo run, its output under ``keep`` (a temporary folder without)."""
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch if keep is None else keep) / "demo"
        r = run_demo(demo, out, live=False, console=quiet, overrides=[
            "plan.allocation.threshold=-1000.0",
            f"phases.formation_timeout_s={args.formation_timeout}",
            "phases.connect_timeout_s=120.0",
        ])
        s = r.summary
        assert s is not None
        formation = [t for t, name, _ in s.phases if name == "formation"]
        intake, missed = intake_per_s(out / "mission.jsonl",
                                      formation[0] if formation else None)
        by_place = late_by_place(out / "mission.jsonl", companion_groups(
            demo.uavs, demo.companions_per_process, min_groups=demo.routers))
    n = demo.uavs
    span = max(r.mission_s, 1e-9)
    comp = [v for k, v in r.child_cpu_s.items() if k.startswith("companion")]
    comp_pct = 100 * sum(comp) / n / span if comp else float("nan")  # per companion
    mock_pct = 100 * r.child_cpu_s.get("mock", float("nan")) / span
    conv = "-" if s.time_to_converge_s is None else f"{s.time_to_converge_s:.1f}"
    p50 = s.state_interval_p50_ms or float("nan")
    p99 = s.state_interval_p99_ms or float("nan")
    late = 100 * (s.missed_ticks or 0.0)
    track_hz = s.loop_rate_hz.get("track", float("nan"))
    ground_missed = missed_share(s.ground_intake, "states")
    gcs_miss = float("nan") if ground_missed is None else 100 * ground_missed
    det_late = s.perception.late_share
    det = "-" if det_late is None else f"{100 * det_late:.1f}"
    rmse_x = s.perception.rmse_over_predicted
    rmse = "-" if rmse_x is None else f"{rmse_x:.2f}"
    row = (f"{'yes' if r.ok else 'no':>3} {r.mission_s:>9.1f} {conv:>7} "
           f"{100 * r.gcs_cpu_s / span:>9.1f} {comp_pct:>15.1f} {mock_pct:>10.1f} "
           f"{p50:>7.1f} {p99:>7.1f} {late:>7.2f} {track_hz:>8.1f} {intake:>8.1f} "
           f"{missed:>8.2f} "
           f"{gcs_miss:>10.2f} {det:>10} {rmse:>6} {len(comp):>5}  {'; '.join(r.reasons)}")
    return Flown(row, r.ok, late, float("nan") if det_late is None else 100 * det_late,
                 float("nan") if rmse_x is None else rmse_x, by_place)


if __name__ == "__main__":
    main()
