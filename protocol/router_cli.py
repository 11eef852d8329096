"""``infoswarm router``: a Zenoh router in a small infoswarm process, for a real fleet.

The ground station runs it; the ground service and the companions open their sessions in
``client`` mode with ``connect = ["tcp/<ground station>:7447"]`` and reach each other
through it (zenoh-python opens a session in router mode: no separate binary to install).
It prints the liveliness tokens it sees come and go, so an operator can tell who is up.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

_ZENOH_SUFFIXES = (".json5", ".json")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)",
    )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT",
        help="another router to connect to (repeatable)",
    )
    parser.add_argument(
        "--zenoh-config", type=Path, default=None, metavar="FILE",
        help="a Zenoh JSON5 config to start from (see deploy/zenoh-router.json5)",
    )
    parser.add_argument(
        "--config", type=Path, default=None, metavar="FILE",
        help="a Zenoh JSON5 config (*.json5, *.json: as --zenoh-config) or infoswarm TOML "
        "settings (their [zenoh] table)",
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
        help="override a [zenoh] setting, e.g. --set multicast_scouting=true",
    )
    parser.add_argument(
        "--log-refusals", action="store_true",
        help="log every refused TLS handshake (Zenoh's log, on stdout)",
    )
    parser.add_argument(
        "--log-acl", action="store_true",
        help="also log every access-control decision, denials included (Zenoh logs them "
        "at TRACE, a line per message: for tests and investigations)",
    )
    parser.add_argument(
        "--mission", default=None,
        help="show only this mission's liveliness tokens (default: every mission's)",
    )


def run(args: argparse.Namespace) -> int:
    from infoswarm.config import load_settings
    from protocol.keys import MissionKeys
    from protocol.transport import (
        ACL_TRACE_LOG,
        REFUSALS_LOG,
        AliveChange,
        Transport,
        enable_zenoh_log,
    )
    from protocol.zenoh_settings import ZenohMode, ZenohSettings

    toml_path: Path | None = args.config
    zenoh_path: Path | None = args.zenoh_config
    if toml_path is not None and toml_path.suffix in _ZENOH_SUFFIXES:
        if zenoh_path is not None:
            print("infoswarm router: give the Zenoh config once (--config FILE.json5 or "
                  "--zenoh-config FILE)", file=sys.stderr)
            return 2
        toml_path, zenoh_path = None, toml_path

    overrides = [*args.overrides, "mode=router"]
    if args.listen:
        overrides.append(f"listen={_toml_list(args.listen)}")
    if args.connect:
        overrides.append(f"connect={_toml_list(args.connect)}")
    if zenoh_path is not None:
        overrides.append(f"config_file={_toml_str(str(zenoh_path))}")
    settings = load_settings(ZenohSettings, toml_path, overrides, section="zenoh")
    assert settings.mode is ZenohMode.ROUTER

    if args.log_acl:
        enable_zenoh_log(ACL_TRACE_LOG)
    elif args.log_refusals:
        enable_zenoh_log(REFUSALS_LOG)
    keys = MissionKeys(args.mission or "all")
    watched = keys.all_alive if args.mission else f"{keys.root}/*/alive/**"
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}

    def show(change: AliveChange) -> None:
        print(f"{'joined' if change.alive else 'left  '} {change.key}", flush=True)

    try:
        with Transport.open(settings, keys) as router:
            router.watch_alive(watched, show, history=True)
            listening = ", ".join(settings.listen) or "the endpoints of its config file"
            print(f"zenoh router {router.zid} listening on {listening}", flush=True)
            while not stop.wait(0.5):
                pass
            print("router stopping", flush=True)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(_toml_str(i) for i in items) + "]"


if __name__ == "__main__":  # pragma: no cover
    from infoswarm.cli import main

    sys.exit(main(["router", *sys.argv[1:]]))
