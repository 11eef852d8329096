"""The operator's commands from another terminal: ``status``, ``hold``, ``land``, ``abort``.

    infoswarm status [--config FILE | --mission NAME --connect ENDPOINT]
    infoswarm hold|land|abort [--uav N] [--config FILE | --mission NAME --connect ENDPOINT]

They join the mission's Zenoh network as a client (``[gcs]`` table of the mission file, or
the flags). A command goes straight to the companions as sender ``operator`` (so it works
even when the ground service is gone); the ground service hears it too and follows.
Each UAV's acknowledgement is printed; the exit code is 0 only if every UAV accepted.
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.settings import GroundSettings
    from protocol.transport import Transport


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="mission TOML ([gcs] table)")
    parser.add_argument("--mission", help="mission name (instead of --config)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="Zenoh router endpoint, e.g. tls/192.168.1.10:7447")
    parser.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                        help="the operator's Zenoh config: its TLS identity "
                        "(<fleet>/zenoh/operator.json5, `infoswarm keys`)")
    parser.add_argument("--wait", type=float, default=3.0,
                        help="seconds to listen for the fleet / the acknowledgements (3)")


def configure_status(parser: argparse.ArgumentParser) -> None:
    _common(parser)


def _configure_command(parser: argparse.ArgumentParser) -> None:
    _common(parser)
    parser.add_argument("--uav", type=int, default=None, help="one UAV (default: all)")


configure_hold = configure_land = configure_abort = _configure_command


def _settings(args: argparse.Namespace) -> GroundSettings:
    from gcs.settings import GroundSettings
    from infoswarm.config import load_settings

    overrides = []
    if args.mission:
        overrides.append(f"mission={args.mission}")
    if args.connect:
        quoted = ", ".join(f'"{c}"' for c in args.connect)
        overrides += ["zenoh.mode=client", f"zenoh.connect=[{quoted}]"]
    if args.zenoh_config is not None:
        path = str(args.zenoh_config).replace("\\", "\\\\").replace('"', '\\"')
        overrides.append(f'zenoh.config_file="{path}"')
    return load_settings(GroundSettings, args.config, overrides, section="gcs")


def _open(settings: GroundSettings, sender: str | None) -> Transport:
    from protocol.keys import MissionKeys
    from protocol.transport import Transport

    return Transport.open(settings.zenoh, MissionKeys(settings.mission, settings.key_root),
                          sender, receive=settings.receive)


def run_status(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from protocol.messages import UavState, UavStatus
    from protocol.receive import Received

    settings = _settings(args)
    statuses: dict[int, UavStatus] = {}
    states: dict[int, UavState] = {}
    lock = threading.Lock()
    with _open(settings, None) as t:
        def on_status(m: Received[UavStatus]) -> None:
            with lock:
                statuses[m.body.uav_id] = m.body

        def on_state(m: Received[UavState]) -> None:
            with lock:
                states[m.body.uav_id] = m.body

        sub_status = t.subscribe(t.keys.all_statuses, UavStatus, on_status)
        sub_state = t.subscribe(t.keys.all_states, UavState, on_state)
        alive = t.watch_alive(t.keys.all_alive, lambda c: None)
        time.sleep(args.wait)
        gcs_up = t.keys.alive_gcs in alive.alive()
        uavs_alive = set(alive.alive_uavs())
        sub_status.close()
        sub_state.close()
        alive.close()
    table = Table(title=f"mission '{settings.mission}'")
    for col in ("UAV", "sensor", "alive", "lifecycle", "mode", "armed", "link s", "failsafe",
                "position ENU m"):
        table.add_column(col)
    for uid in sorted(set(statuses) | set(states) | uavs_alive):
        st, pos = statuses.get(uid), states.get(uid)
        table.add_row(
            str(uid),
            "-" if st is None or st.sensor is None else st.sensor.value,
            "yes" if uid in uavs_alive else "no",
            "-" if st is None else st.lifecycle.value,
            "-" if st is None else st.mode,
            "-" if st is None else ("yes" if st.armed else "no"),
            "-" if st is None or st.link_age_s is None else f"{st.link_age_s:.2f}",
            "-" if st is None else st.failsafe.value,
            "-" if pos is None else "({:.1f}, {:.1f}, {:.1f})".format(*pos.position),
        )
    console = Console()
    console.print(table)
    console.print(f"ground service: {'up' if gcs_up else 'not seen'}")
    return 0


def _run_command(kind_name: str, args: argparse.Namespace) -> int:
    from rich.console import Console

    from gcs.operator_commands import operator_command
    from protocol.keys import OPERATOR
    from protocol.messages import AckResult, CommandKind

    settings = _settings(args)
    kind = CommandKind(kind_name)
    console = Console()
    with _open(settings, OPERATOR) as t:
        out = operator_command(t, kind, args.uav, args.wait)
    acks = out.acks
    for uid in sorted(out.expected | set(acks)):
        a = acks.get(uid)
        if a is None:
            console.print(f"UAV {uid}: [red]no acknowledgement[/] within {args.wait:.0f} s "
                          "(its companion is gone or out of reach: infoswarm status)")
        else:
            colour = "green" if a.result is AckResult.ACCEPTED else "red"
            why = f" ({a.reason})" if a.reason else ""
            console.print(f"UAV {uid}: [{colour}]{a.result.value}[/]{why}")
    if not out.expected:
        console.print(f"[red]'{kind.value}' reached nobody:[/] no UAV is online in mission "
                      f"'{settings.mission}' within {args.wait:.0f} s")
    elif not out.ok:
        refused = sorted(u for u in out.expected if u not in acks
                         or acks[u].result is not AckResult.ACCEPTED)
        console.print(f"[red]'{kind.value}' not done by UAVs {refused}[/] (reasons above)")
    return 0 if out.ok else 1


def run_hold(args: argparse.Namespace) -> int:
    return _run_command("hold", args)


def run_land(args: argparse.Namespace) -> int:
    return _run_command("land", args)


def run_abort(args: argparse.Namespace) -> int:
    return _run_command("abort", args)
