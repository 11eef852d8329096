"""``infoswarm mock``: run mock MAVLink vehicles in this process until interrupted.

Vehicle ``i`` (system id ``first_sysid + i``) sends to ``127.0.0.1:(P + i)`` and answers
whoever talks to it, as PX4 SITL does; so ``udpin://0.0.0.0:P+i`` in MAVSDK, pymavlink,
MAVProxy or QGroundControl finds it. SIGINT and SIGTERM stop it cleanly. With a signing
key (``--signing-keys <fleet>/mavlink``: vehicle i's ``uav-<i>.key``) every
unsigned, wrongly signed or replayed input is refused; the refusals are counted and
printed per vehicle and kind when it stops.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_bridge.mock import MockFleet


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", type=int, default=1, help="number of vehicles (default 1)")
    parser.add_argument(
        "--base-port",
        type=int,
        default=14540,
        help="vehicle i sends to this port + i (default 14540, PX4 SITL's offboard port)",
    )
    parser.add_argument("--flavour", choices=["px4", "ardupilot"], help="autopilot to mimic")
    parser.add_argument("--config", type=Path, help="TOML settings file (its [mock] table)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a setting"
    )
    parser.add_argument(
        "--signing-keys", type=Path, default=None, metavar="DIR",
        help="MAVLink 2 signing: vehicle i uses DIR/uav-<i>.key (a fleet's mavlink/ folder, "
        "`infoswarm keys`) and refuses unsigned or wrongly signed input",
    )
    parser.add_argument("--speed", type=float, default=1.0, help="simulated s per wall s")
    parser.add_argument("--seed", type=int, default=0, help="seed of wind, GPS error, faults")


def run(args: argparse.Namespace) -> int:
    from infoswarm.config import load_settings
    from infoswarm.errors import FieldProblem, SettingsError
    from sim_bridge.mock import MockError, MockFleet, MockSettings

    overrides = list(args.set)
    if args.signing_keys is not None:
        path = str(args.signing_keys).replace("\\", "\\\\").replace('"', '\\"')
        overrides.append(f'signing.key_dir="{path}"')
    if args.flavour:
        overrides.append(f"flavour={args.flavour}")
    settings = load_settings(MockSettings, args.config, overrides, section="mock")
    problems = []
    last = 256 - settings.first_sysid
    if not 1 <= args.count <= last:
        problems.append(
            FieldProblem("--count", args.count, f"must be within [1, {last}] (system ids <= 255)")
        )
    if not 0 <= args.base_port <= 65535 - args.count + 1:
        problems.append(FieldProblem("--base-port", args.base_port, "port + count must fit"))
    if not 0 < args.speed <= 100:
        problems.append(FieldProblem("--speed", args.speed, "must be within (0, 100]"))
    if problems:
        raise SettingsError(problems)

    try:
        fleet = MockFleet(
            count=args.count,
            settings=settings,
            base_port=args.base_port,
            speed=args.speed,
            seed=args.seed,
        )
    except OSError as exc:
        raise MockError(f"cannot open the vehicles' UDP sockets: {exc}") from exc
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    started = time.monotonic()
    try:
        _print_table(fleet, settings.flavour.value, args.speed)
        fleet.run(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        fleet.close()
    dropped = sum(sum(e.drops.values()) for e in fleet.endpoints)
    wall = time.monotonic() - started
    print(
        f"stopped after {fleet.time:.1f} s simulated in {wall:.1f} s "
        f"({fleet.overruns} times behind schedule); {dropped} malformed or refused inputs"
    )
    for i, e in enumerate(fleet.endpoints):
        if e.drops:
            kinds = ", ".join(f"{n} {drop.value}" for drop, n in sorted(e.drops.items()) if n)
            print(f"  vehicle {i}: {kinds}")
    if fleet.tick_lateness:
        late = sorted(fleet.tick_lateness)
        took = sorted(fleet.tick_duration)
        p99 = int(0.99 * (len(late) - 1))
        print(
            f"step lateness p50 {1e3 * late[len(late) // 2]:.2f} ms, p99 {1e3 * late[p99]:.2f} ms;"
            f" step duration p50 {1e3 * took[len(took) // 2]:.2f} ms, p99 {1e3 * took[p99]:.2f} ms"
        )
    return 0


def _print_table(fleet: MockFleet, flavour: str, speed: float) -> None:
    print(f"infoswarm mock: {len(fleet)} {flavour} vehicle(s), speed x{speed:g}")
    print(f"{'vehicle':>7} {'sysid':>5}  {'listens on':<21} {'sends to':<21} home (lat, lon, alt)")
    for i in range(len(fleet)):
        host, port = fleet.address(i)
        peer = fleet.client_address(i)
        to = f"{peer[0]}:{peer[1]}" if peer else "(first sender)"
        h = fleet.homes[i]
        print(
            f"{i:>7} {fleet.sysid(i):>5}  {host + ':' + str(port):<21} {to:<21} "
            f"{h.lat:.7f}, {h.lon:.7f}, {h.alt:.2f}"
        )
    print("Ctrl-C or SIGTERM stops.", flush=True)
