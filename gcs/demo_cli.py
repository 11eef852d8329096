"""``infoswarm demo``: the whole mission against mock vehicles on this machine.

    infoswarm demo [--uavs N] [--duration S] [--out DIR] [--set KEY=VALUE ...]

Starts a Zenoh router, N mock vehicles and N companions (each its own process), runs the
ground service here, plans, flies the mission against the moving target, lands, and writes
into DIR: the plan report (plan/), the mission log (mission.jsonl), the pictures and the
summary (summary.json, summary.md). Exits 0 when the mission succeeded, 1 with the reasons
otherwise. ``--set`` overrides the ground service's settings (``[gcs]`` keys, e.g.
``--set phases.formation_timeout_s=90``).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--uavs", type=int, default=6, help="mock vehicles and companions (6)")
    parser.add_argument("--lidars", type=int, default=None,
                        help="how many of them carry a LiDAR (default: one in six, at least 1)")
    parser.add_argument("--duration", type=float, default=60.0,
                        help="seconds of tracking once the formation is reached (60)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a ground-service setting")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation's noise")
    parser.add_argument("--no-live", action="store_true", help="no live table, log lines only")
    parser.add_argument("--web", metavar="HOST:PORT", default=None,
                        help="serve the operator's web console there (docs/console.md)")
    parser.add_argument("--routers", type=int, default=1,
                        help="linked Zenoh routers the companions are spread over (1)")
    parser.add_argument("--insecure", action="store_true",
                        help="no TLS, no access control, no MAVLink signing (default: a "
                        "throwaway fleet of keys in <out>/fleet, everything authenticated)")


def run(args: argparse.Namespace) -> int:
    from gcs.demo import DemoSettings
    from gcs.demo_run import run_demo
    from infoswarm.config import load_settings

    demo = load_settings(DemoSettings, None, [
        f"uavs={args.uavs}", f"duration_s={args.duration}", f"seed={args.seed}",
        f"routers={args.routers}",
        *([f"lidars={args.lidars}"] if args.lidars is not None else []),
        *(["secure=false"] if args.insecure else []),
    ])
    if args.insecure:
        from rich.console import Console

        Console(stderr=True).print(
            "[bold red]INSECURE DEMO:[/] Zenoh without TLS or access control, MAVLink "
            "unsigned: anyone who reaches these ports can command the vehicles."
        )
    result = run_demo(demo, args.out, overrides=args.overrides, live=not args.no_live,
                      web=args.web)
    return 0 if result.ok else 1
