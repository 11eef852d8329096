"""``infoswarm plan``: plan a formation and print its report against the baselines.

    infoswarm plan [--config FILE] [--set key=value ...] [--ground] [--out DIR]
                   [--no-monte-carlo] [--robustness] [--paper-figures]

Settings come from the ``[plan]`` table of FILE, then the ``--set`` overrides (keys relative
to that table, e.g. ``--set grid.d_min_m=8``); ``--ground`` is ``--set ground=true``.
Writes into DIR: plan.json (the recommended plan), plans/<variant>.json, report.json,
report.md, formation_<variant>.png and coverage_rose.png; the Monte Carlo check of log det F
(montecarlo.png; a few seconds, ``--no-monte-carlo`` skips it), with ``--robustness`` its
artefact checks (another seed, twice the scans, a tighter tolerance: ~4x its time), and with
``--paper-figures`` the paper's remaining planning figures (paper_*.png; a few seconds).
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
    parser.add_argument("--no-monte-carlo", action="store_true",
                        help="skip the single-scan Monte Carlo check of log det F")
    parser.add_argument("--robustness", action="store_true",
                        help="re-run the Monte Carlo with another seed, twice the scans and a "
                        "tighter Gauss-Newton tolerance, and report the shifts")
    parser.add_argument("--paper-figures", action="store_true",
                        help="add the paper's remaining planning figures (greedy convergence, "
                        "discretisation, noise inflation, run time against |V|)")


def run(args: argparse.Namespace) -> int:
    import time

    from rich.console import Console
    from rich.table import Table as RichTable

    from gcs.plan_checks_report import paper_tables, refinement_verdict, scan_lines
    from gcs.plan_report import (
        Table,
        allocation_table,
        check_sections,
        formation_table,
        write_report,
    )
    from gcs.planning import PlanSettings, plan_formation
    from gcs.planning.checks import scan_report
    from gcs.planning.compare import compare_allocations
    from gcs.planning.paper_figures import paper_figures
    from infoswarm.config import load_settings

    overrides = list(args.overrides) + (["ground=true"] if args.ground else [])
    settings = load_settings(PlanSettings, args.config, overrides, section="plan")
    result = plan_formation(settings, created_unix=time.time())
    rows = compare_allocations(settings, time.perf_counter)
    scans = None if args.no_monte_carlo else scan_report(result, robust=args.robustness)
    paper = paper_figures(settings, time.perf_counter) if args.paper_figures else None
    written = write_report(result, rows, args.out, scans, paper)

    console = Console(width=max(170, Console().width), highlight=False)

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
    checks, _ = check_sections(result, scans, paper)
    readings = {title: reading for title, _, _, reading in paper_tables(paper)} if paper else {}
    for t in checks:
        show(t)
        if t is checks[0]:
            console.print(refinement_verdict(result))
        elif scans is not None and t is checks[1]:
            for line in scan_lines(scans, result):
                console.print(line)
        elif t.title in readings:
            console.print(f"paper: {readings[t.title]}")
    for note in result.notes:
        console.print(f"note: {note}")
    console.print(f"recommended plan: {result.plan.variant} ({result.plan.size} UAVs, "
                  f"leader slot {result.plan.leader}) -> {args.out / 'plan.json'}")
    console.print(f"wrote {len(written)} files into {args.out}")
    return 0
