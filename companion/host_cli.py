"""``infoswarm companions``: several whole companions in one process (simulation only).

::

    infoswarm companions --uav 0:lidar:udpin:127.0.0.1:14540 --uav 1:camera:udpin:127.0.0.1:14541 \\
        [--fleet /etc/infoswarm/fleet] [--config deploy/companion.toml] [--set mission=demo]

Each ``--uav ID:SENSOR:MAVLINK_URL[@PORT]`` is one companion, exactly ``infoswarm companion
--uav-id ID --sensor SENSOR --mavlink URL [--detection-port PORT]`` with the same file and
``--set``s, but sharing
this process (:mod:`companion.host`). With ``--fleet DIR`` (a fleet's key folder, as
``infoswarm keys`` writes it) each companion is secured as one alone on its aircraft: its
Zenoh session speaks as ``uav-<ID>`` (``DIR/zenoh/uav-<ID>.json5``: its own certificate, so
the router's ACL lets it put only on UAV ID's keys) and it signs MAVLink with
``DIR/mavlink/uav-<ID>.key``. On an aircraft, run ``infoswarm companion``.
SIGTERM or SIGINT stop them all (each holds its vehicle and closes, as one alone does).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from companion.settings import CompanionSettings

log = logging.getLogger(__name__)


def _uav(spec: str) -> tuple[int, str, str, int | None]:
    head, _, port = spec.partition("@")
    parts = head.split(":", 2)
    if (len(parts) != 3 or not parts[0].isdigit() or parts[1] not in ("camera", "lidar")
            or (port and not port.isdigit())):
        raise argparse.ArgumentTypeError(
            f"--uav {spec!r}: expected ID:SENSOR:MAVLINK_URL[@DETECTOR_PORT], SENSOR camera or "
            "lidar"
        )
    return int(parts[0]), parts[1], parts[2], int(port) if port else None


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--uav", type=_uav, action="append", required=True,
                        metavar="ID:SENSOR:URL[@PORT]",
                        help="one companion (repeatable); @PORT: its local detector's UDP port "
                        "(as infoswarm companion --detection-port)")
    parser.add_argument("--fleet", type=Path, metavar="DIR",
                        help="the fleet's key folder: each companion's own Zenoh identity "
                        "(uav-<ID>) and MAVLink signing key (docs/security.md)")
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML settings file")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a setting of every companion, e.g. --set mission=demo (repeatable)",
    )
    parser.add_argument("--per-loop", type=_per_loop, default=None, metavar="N",
                        help="companions ticked by one loop thread (default: one loop for "
                        "all; companion.host.FleetHost)")


def _per_loop(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"--per-loop {text!r}: a whole number, at least 1")
    return int(text)


def host_settings(args: argparse.Namespace) -> list[CompanionSettings]:
    """Each companion's settings: the file, the ``--set``s, its own ``--uav`` and, with
    ``--fleet``, its own keys (last: a ``--set`` cannot give it another UAV's)."""
    from companion.settings import CompanionSettings
    from infoswarm.config import load_settings
    from infoswarm.fleetkeys import Fleet
    from protocol.security import uav_key_settings

    return [
        load_settings(CompanionSettings, args.config, [
            *args.set, f"uav_id={uav}", f"sensor={sensor}", f'mavlink.url="{url}"',
            *([] if port is None else ["detections.enabled=true", f"detections.udp_port={port}"]),
            *([] if args.fleet is None else uav_key_settings(Fleet(args.fleet), uav)),
        ], section="companion")
        for uav, sensor, url, port in args.uav
    ]


def run(args: argparse.Namespace) -> int:
    from companion.host import FleetHost

    settings = host_settings(args)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del frame
        log.warning("signal %d: stopping every companion", signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if settings:  # Zenoh's threads are the process's: every companion's sessions share them
        from companion.runtime import apply_zenoh_runtime

        apply_zenoh_runtime(settings[0].zenoh_runtime)  # before the first session opens
    host = FleetHost(settings, per_loop=args.per_loop)
    print(f"companions of UAVs {', '.join(str(s.uav_id) for s in settings)} in one process"
          + (f", each with its own keys from {args.fleet}" if args.fleet else ", unsecured"),
          flush=True)
    code = host.run(stop)
    for uav, why in host.failed.items():
        print(f"companion of UAV {uav} did not start: {why}", flush=True)
    print("companions stopped", flush=True)
    return code
