"""The ``infoswarm`` command: one entry point, a subcommand per job.

Each subcommand lives in the package it belongs to, as a module with two functions::

    def configure(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

``configure`` only declares arguments (keep its module's imports light: heavy imports go
inside ``run``), so that ``infoswarm --help`` stays fast. A module that is not there yet is
left out of the command.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from types import ModuleType

from infoswarm import __version__
from infoswarm.errors import InfoswarmError

# name -> (module, one-line help). Order is the order of `infoswarm --help`.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("gcs.demo_cli", "fly a whole mission against mock vehicles on this machine"),
    "plan": ("gcs.plan_cli", "plan a formation and print its report against the baselines"),
    "simulate": ("sim_bridge.simulate_cli", "fly a planned formation in the offline simulator"),
    "launch": ("gcs.launch_cli", "run the ground service for a real fleet"),
    "status": ("gcs.operator_cli", "show the fleet's status"),
    "hold": ("gcs.operator_cli", "command the fleet (or one UAV) to hold"),
    "land": ("gcs.operator_cli", "command the fleet (or one UAV) to land"),
    "abort": ("gcs.operator_cli", "abort the mission: every UAV holds, then lands"),
    "report": ("gcs.report_cli", "turn a mission log back into tables and pictures"),
    "companion": ("companion.cli", "run the companion daemon of one UAV"),
    "companions": ("companion.host_cli", "run several companions in one process (simulation)"),
    "mock": ("sim_bridge.mock_cli", "run mock MAVLink vehicles (no autopilot binary needed)"),
    "router": ("protocol.router_cli", "run a Zenoh router for a fleet"),
    "keys": ("infoswarm.keys_cli", "make a fleet's CA, identities and MAVLink keys"),
}


def _load(module: str) -> ModuleType | None:
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module.startswith(exc.name):
            return None  # not built yet
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="infoswarm",
        description="Ground control and companion service for cooperative-perception swarms.",
    )
    parser.add_argument("--version", action="version", version=f"infoswarm {__version__}")
    parser.add_argument(
        "--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"]
    )
    subs = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = _load(module_name)
        if module is None:
            continue
        sub = subs.add_parser(name, help=help_text, description=help_text)
        configure = getattr(module, f"configure_{name}", None) or module.configure
        configure(sub)
        sub.set_defaults(_run=getattr(module, f"run_{name}", None) or module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        code: int = args._run(args)
    except InfoswarmError as exc:
        print(f"infoswarm {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"infoswarm {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
