"""``infoswarm companions``: several whole companions in one process (simulation only).

::

    infoswarm companions --uav 0:lidar:udpin:127.0.0.1:14540 --uav 1:camera:udpin:127.0.0.1:14541 \\
        [--config deploy/companion.toml] [--set mission=demo]

Each ``--uav ID:SENSOR:MAVLINK_URL[@PORT]`` is one companion, exactly ``infoswarm companion
--uav-id ID --sensor SENSOR --mavlink URL [--detection-port PORT]`` with the same file and
``--set``s, but sharing
this process (:mod:`companion.host`). On an aircraft, run ``infoswarm companion``.
SIGTERM or SIGINT stop them all (each holds its vehicle and closes, as one alone does).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path
from types import FrameType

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
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML settings file")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a setting of every companion, e.g. --set mission=demo (repeatable)",
    )


def run(args: argparse.Namespace) -> int:
    from companion.host import FleetHost
    from companion.settings import CompanionSettings
    from infoswarm.config import load_settings

    settings = [
        load_settings(CompanionSettings, args.config, [
            *args.set, f"uav_id={uav}", f"sensor={sensor}", f'mavlink.url="{url}"',
            *([] if port is None else ["detections.enabled=true", f"detections.udp_port={port}"]),
        ], section="companion")
        for uav, sensor, url, port in args.uav
    ]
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
    host = FleetHost(settings)
    print(f"companions of UAVs {', '.join(str(s.uav_id) for s in settings)} in one process",
          flush=True)
    code = host.run(stop)
    for uav, why in host.failed.items():
        print(f"companion of UAV {uav} did not start: {why}", flush=True)
    print("companions stopped", flush=True)
    return code
