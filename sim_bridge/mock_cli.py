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

from infoswarm.domain.plan import Sensor

if TYPE_CHECKING:
    from infoswarm.errors import FieldProblem
    from protocol.transport import Transport
    from sim_bridge.mock import MockFleet, MockSettings
    from sim_bridge.sensing.driver import SensorDriver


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
    parser.add_argument(
        "--world-priority", type=int, default=None, metavar="NICE",
        help="run at this nice value (e.g. -10; lower runs first): on a machine that also runs "
        "the software under test, the simulated aircraft keep their clock as real ones "
        "would on their own processors (needs the privilege to lower a nice value; "
        "without it the mock says so and runs at its own)",
    )
    sensing = parser.add_argument_group("simulated sensors (docs/perception.md)")
    sensing.add_argument(
        "--sensors", metavar="KINDS",
        help="camera or lidar per vehicle, comma-separated (one name: every vehicle)",
    )
    sensing.add_argument(
        "--detection-base-port", type=int, metavar="PORT",
        help="vehicle i sends its detections to 127.0.0.1:PORT+i (its companion's)",
    )
    sensing.add_argument("--zenoh-connect", metavar="ENDPOINT",
                         help="where the target's truth is, e.g. tls/127.0.0.1:7447")
    sensing.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                         help="the simulator's Zenoh config: its TLS identity "
                         "(<fleet>/zenoh/sim.json5, `infoswarm keys`)")
    sensing.add_argument("--mission", default="default", help="mission name (keys' prefix)")
    sensing.add_argument("--exposure-log", type=Path, default=None, metavar="FILE",
                         help="write each exposure's true pose to FILE (CSV; a diagnostic for "
                         "benchmarks/residuals.py --exposures)")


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
    sensors = _sensor_list(args, problems)
    if args.world_priority is not None and not -20 <= args.world_priority <= 19:
        problems.append(FieldProblem("--world-priority", args.world_priority,
                                     "must be within [-20, 19] (a nice value)"))
    if problems:
        raise SettingsError(problems)
    if args.world_priority is not None:
        print(world_priority(args.world_priority), flush=True)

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
    transport: Transport | None = None
    driver: SensorDriver | None = None
    try:
        if sensors:
            transport, driver = _start_sensors(fleet, settings, sensors, args)
        _print_table(fleet, settings.flavour.value, args.speed)
        fleet.run(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        fleet.close()
        if driver is not None:
            driver.close()
            print(f"simulated sensors: {driver.counts()}")
        if transport is not None:
            transport.close()
    dropped = sum(sum(e.drops.values()) for e in fleet.endpoints)
    wall = time.monotonic() - started
    from sim_bridge.mock.fleet import MAX_LAG_PERIODS

    print(
        f"stopped after {fleet.time:.1f} s simulated in {wall:.1f} s "
        f"({fleet.overruns} times skipped ahead, {MAX_LAG_PERIODS} step or more behind "
        "schedule); "
        f"{dropped} malformed or refused inputs"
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


def world_priority(nice: int) -> str:
    """Set this process's nice value (and its scheduling group's:
    :func:`infoswarm.scheduling.set_group_nice`); what happened, in a line. At 48 UAVs the
    mock's nice of -10 alone left it one share in seven (0.30 of a core; with its group's
    nice it took 0.43, and without it ran 130 ms behind its clock)."""
    import os

    from infoswarm.scheduling import set_group_nice

    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:
        return (f"world priority: nice {nice} refused ({exc.strerror}); the simulated "
                f"aircraft run at nice {os.getpriority(os.PRIO_PROCESS, 0)} and may fall "
                "behind their clock on a busy machine")
    return (f"world priority: nice {nice}{set_group_nice(nice)}; the simulated aircraft run "
            "before the software under test")


def _sensor_list(args: argparse.Namespace, problems: list[FieldProblem]) -> list[Sensor]:
    from infoswarm.errors import FieldProblem as Problem

    if not args.sensors:
        return []
    names = [n.strip() for n in args.sensors.split(",")]
    if len(names) == 1:
        names *= args.count
    bad = [n for n in names if n not in ("camera", "lidar")]
    if bad or len(names) != args.count:
        problems.append(Problem("--sensors", args.sensors,
                                f"camera or lidar, one or {args.count} of them"))
        return []
    if args.detection_base_port is None or not 1 <= args.detection_base_port <= 65536 - args.count:
        problems.append(Problem("--detection-base-port", args.detection_base_port,
                                "required with --sensors; port + count must fit in 1..65535"))
    if not args.zenoh_connect:
        problems.append(Problem("--zenoh-connect", args.zenoh_connect,
                                "required with --sensors (the target's truth comes from there)"))
    return [Sensor(n) for n in names]


def _start_sensors(
    fleet: MockFleet, settings: MockSettings, sensors: list[Sensor], args: argparse.Namespace
) -> tuple[Transport, SensorDriver]:
    from protocol.keys import MissionKeys
    from protocol.transport import Transport
    from protocol.zenoh_settings import ZenohMode, ZenohSettings
    from sim_bridge.sensing.driver import Assignment, ExposureLog, attach

    zenoh = ZenohSettings(mode=ZenohMode.CLIENT, connect=(args.zenoh_connect,),
                          config_file=args.zenoh_config)
    transport = Transport.open(zenoh, MissionKeys(args.mission), None)
    exposures: ExposureLog | None = None
    try:
        assignments = [Assignment(i, s, args.detection_base_port + i)
                       for i, s in enumerate(sensors)]
        exposures = None if args.exposure_log is None else ExposureLog(args.exposure_log)
        driver, _ = attach(fleet, assignments, settings.sensing, transport, exposures)
    except BaseException:
        if exposures is not None:
            exposures.close()
        transport.close()
        raise
    print(f"simulated sensors: {', '.join(s.value for s in sensors)}; detections to "
          f"127.0.0.1:{args.detection_base_port}+i; truth from {args.zenoh_connect}")
    return transport, driver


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
