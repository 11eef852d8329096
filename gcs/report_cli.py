"""``infoswarm report LOG``: a mission log back into its summary, tables and pictures.

    infoswarm report out/demo/mission.jsonl [--out DIR] [--tolerance M] [--web HOST:PORT]

Prints the same summary the ground service printed at the end of the flight (both come
from :func:`gcs.summary.summarize` over the log) and draws the trajectories and the slot
error over time into DIR (default: the log's folder).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="a mission log (mission.jsonl)")
    parser.add_argument("--out", type=Path, default=None, help="where the pictures go")
    parser.add_argument("--tolerance", type=float, default=0.5,
                        help="slot error counted as converged, m (default 0.5)")
    parser.add_argument("--web", metavar="HOST:PORT", default=None,
                        help="then play the log back in the web console there, with a time "
                        "slider (until Ctrl-C; docs/console.md)")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from gcs.mission_figures import draw_slot_errors, draw_trajectories
    from gcs.missionlog import ReadStats, read_log
    from gcs.runner import summary_table
    from gcs.summary import collect, summarize
    from infoswarm.errors import FieldProblem, SettingsError

    if not args.log.is_file():
        raise SettingsError([FieldProblem("LOG", str(args.log), "file not found")])
    out = args.out or args.log.parent
    out.mkdir(parents=True, exist_ok=True)
    stats = ReadStats()
    records = list(read_log(args.log, stats))
    flight = collect(records)
    summary = summarize(records, args.tolerance)
    console = Console()
    console.print(summary_table(summary))
    for reason in summary.reasons():
        console.print(f"[bold red]did not succeed:[/] {reason}")
    if stats.malformed:
        console.print(f"[yellow]{stats.malformed} malformed lines skipped[/]")
    (out / "report_summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    draw_trajectories(flight, out / "trajectories.png")
    draw_slot_errors(flight, out / "slot_errors.png", args.tolerance)
    console.print(f"read {stats.records} records; wrote report_summary.json, "
                  f"trajectories.png, slot_errors.png into {out}")
    if args.web is not None:
        from gcs.console.launch import serve_replay

        serve_replay(args.log, args.web, console)
    return 0
