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
    from companion.daemon import Companion
    from companion.link.mavlink import MavlinkLink
    from companion.sensing.wiring import open_detections
    from companion.settings import CompanionSettings
    from companion.wire import MissionWire
    from infoswarm.config import load_settings
    from protocol.keys import MissionKeys, uav_sender
    from protocol.transport import Transport

    settings = load_settings(CompanionSettings, args.config, _overrides(args), section="companion")
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del frame
        log.warning("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    keys = MissionKeys(settings.mission, settings.key_root)
    with Transport.open(
        settings.zenoh, keys, uav_sender(settings.uav_id), receive=settings.receive
    ) as transport:
        wire = MissionWire(transport, settings.uav_id)
        link = MavlinkLink(settings.mavlink, telemetry_hz=settings.control.rate_hz)
        detections = None
        try:
            if settings.detections.enabled:
                detections = open_detections(settings, transport)
            link.connect()
        except Exception:
            if detections is not None:
                detections.close()
            wire.close()
            raise
        companion = Companion(settings, link, wire, detections=detections)
        print(
            f"companion of UAV {settings.uav_id} ({settings.sensor}) on {settings.mavlink.url}, "
            f"mission {keys.prefix}"
            + (f", detector on 127.0.0.1:{settings.detections.udp_port}" if detections else ""),
            flush=True,
        )
        companion.run(stop)
    print(f"companion of UAV {settings.uav_id} stopped", flush=True)
    return 0
