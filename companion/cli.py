"""``infoswarm companion``: run the daemon of one UAV.

::

    infoswarm companion --uav-id 3 --sensor camera --mavlink udpin:0.0.0.0:14543 \\
        [--config deploy/companion.toml] [--set failsafe.link_regained_action=land]

The file's ``[companion]`` table and the ``--set`` overrides fill
:class:`companion.settings.CompanionSettings`; the three flags override both. SIGTERM or
SIGINT hand an airborne vehicle to its hold, then close the link and the Zenoh session.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path
from types import FrameType

from infoswarm.startup import freeze_startup_objects

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--uav-id", type=int, help="this UAV's id (0..255)")
    parser.add_argument("--sensor", choices=["camera", "lidar"], help="the sensor it carries")
    parser.add_argument("--mavlink", metavar="URL", help="e.g. udpin:0.0.0.0:14540, /dev/ttyS1")
    parser.add_argument(
        "--detection-port", type=int, metavar="PORT",
        help="listen for the local detector's UDP JSON on 127.0.0.1:PORT (turns detections "
        "on; docs/perception.md)",
    )
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML settings file")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a setting, e.g. --set mission=demo (repeatable)",
    )


def _overrides(args: argparse.Namespace) -> list[str]:
    out = list(args.set)
    if args.uav_id is not None:
        out.append(f"uav_id={args.uav_id}")
    if args.sensor is not None:
        out.append(f'sensor="{args.sensor}"')
    if args.mavlink is not None:
        out.append(f'mavlink.url="{args.mavlink}"')
    if getattr(args, "detection_port", None) is not None:
        out += ["detections.enabled=true", f"detections.udp_port={args.detection_port}"]
    return out


def run(args: argparse.Namespace) -> int:
    from companion.host import open_companion
    from companion.runtime import apply_zenoh_runtime
    from companion.settings import CompanionSettings
    from infoswarm.config import load_settings

    settings = load_settings(CompanionSettings, args.config, _overrides(args), section="companion")
    apply_zenoh_runtime(settings.zenoh_runtime)  # before the first Zenoh session opens
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del frame
        log.warning("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    companion, transport = open_companion(settings)
    with transport:
        print(
            f"companion of UAV {settings.uav_id} ({settings.sensor}) on {settings.mavlink.url}, "
            f"mission {transport.keys.prefix}"
            + (f", detector on 127.0.0.1:{settings.detections.udp_port}"
               if settings.detections.enabled else ""),
            flush=True,
        )
        freeze_startup_objects()
        companion.run(stop)
    print(f"companion of UAV {settings.uav_id} stopped", flush=True)
    return 0
