"""``infoswarm plan``: plan a formation and print its report against the baselines.

    infoswarm plan [--config FILE] [--set key=value ...] [--ground] [--out DIR]

Settings come from the ``[plan]`` table of FILE, then the ``--set`` overrides (keys relative
to that table, e.g. ``--set grid.d_min_m=8``); ``--ground`` is ``--set ground=true``.
Writes into DIR: plan.json (the recommended plan), plans/<variant>.json, report.json,
report.md, formation_<variant>.png and coverage_rose.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="TOML file with a [plan] table")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override one setting (repeatable)")
    parser.add_argument("--ground", action="store_true",
                        help="ground target: recommend a plan with no UAV below it")
    parser.add_argument("--out", type=Path, default=Path("out/plan"),
                        help="directory for the plan, report and pictures (default out/plan)")


def run(args: argparse.Namespace) -> int:
    import time

    from rich.console import Console
    from rich.table import Table as RichTable

    from gcs.plan_report import Table, allocation_table, formation_table, write_report
    from gcs.planning import PlanSettings, plan_formation
    from gcs.planning.compare import compare_allocations
    from infoswarm.config import load_settings

    overrides = list(args.overrides) + (["ground=true"] if args.ground else [])
    settings = load_settings(PlanSettings, args.config, overrides, section="plan")
    result = plan_formation(settings, created_unix=time.time())
    rows = compare_allocations(settings, time.perf_counter)
    written = write_report(result, rows, args.out)

    console = Console(width=max(140, Console().width), highlight=False)

    def show(t: Table) -> None:
        table = RichTable(title=t.title)
        for c in t.columns:
            table.add_column(c, justify="left" if c in ("formation", "method", "note")
                             else "right")
        for r in t.rows:
            table.add_row(*r)
        console.print(table)

    show(formation_table(result))
    show(allocation_table(rows))
    for note in result.notes:
        console.print(f"note: {note}")
    console.print(f"recommended plan: {result.plan.variant} ({result.plan.size} UAVs, "
                  f"leader slot {result.plan.leader}) -> {args.out / 'plan.json'}")
    console.print(f"wrote {len(written)} files into {args.out}")
    return 0
