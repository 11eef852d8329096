"""``infoswarm launch``: the ground service for a real fleet (companions run elsewhere).

    infoswarm launch --config FILE [--set KEY=VALUE ...] [--out DIR] [--no-live]

Reads the ``[gcs]`` table of FILE (``deploy/mission.example.toml``), joins the Zenoh network
it names, waits for the UAVs, plans, and flies the mission; the operator watches the live
table and can steer from another terminal (``infoswarm status | hold | land | abort``).
Ctrl-C once: hold; twice: land; three times: leave (the companions' failsafes take over).
Writes the mission log and summary into DIR (default ``out/mission-<UTC time>``).
``--resume LOG`` takes over the mission of a ground service that died (gcs/resume.py).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, required=True, help="mission TOML ([gcs] table)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a [gcs] setting (repeatable)")
    parser.add_argument("--out", type=Path, default=None, help="where the log and summary go")
    parser.add_argument("--no-live", action="store_true", help="no live table, log lines only")
    parser.add_argument("--resume", type=Path, default=None, metavar="LOG",
                        help="take over the mission in LOG (the mission.jsonl of a ground "
                        "service that died mid-mission): same plan, same phase")
    parser.add_argument("--timeout", type=float, default=3600.0,
                        help="leave the loop after this many seconds (default 3600)")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from gcs.missionlog import MissionLog
    from gcs.runner import close_out, open_transport, print_outcome, run_mission, summary_table
    from gcs.service import GroundService
    from gcs.settings import GroundSettings
    from infoswarm.config import load_settings

    settings = load_settings(GroundSettings, args.config, args.overrides, section="gcs")
    point = None
    if args.resume is not None:
        from gcs.missionlog import read_log
        from gcs.resume import resume_point
        from infoswarm.errors import FieldProblem, SettingsError

        if not args.resume.is_file():
            raise SettingsError([FieldProblem("--resume", str(args.resume), "file not found")])
        point = resume_point(read_log(args.resume))
        if point is None:
            raise SettingsError([FieldProblem(
                "--resume", str(args.resume),
                "no mission to take over: the log has no plan, or it ended outside the "
                "formation, track and hold phases")])
    out = args.out or Path("out") / time.strftime("mission-%Y%m%dT%H%M%SZ", time.gmtime())
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    mlog = MissionLog(out / "mission.jsonl")
    with open_transport(settings) as transport:
        service = GroundService(settings, transport, mlog)
        try:
            service.start()
            if point is not None:
                service.resume_from(point)
            console.print(f"ground service up: mission '{settings.mission}', "
                          f"log {mlog.path}")
            run_mission(service, live=not args.no_live and console.is_terminal,
                        timeout_s=args.timeout, console=console)
        finally:
            service.close()
    summary = close_out(service, mlog, out)
    console.print(summary_table(summary))
    return print_outcome(console, summary)  # the reason on the console, 1 if not a success
