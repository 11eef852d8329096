"""``infoswarm keys``: make and keep a fleet's keys (see :mod:`infoswarm.fleetkeys`).

::

    infoswarm keys init   --fleet DIR --uavs 0-5 [--router-host 192.168.10.1] [--force]
    infoswarm keys add    --fleet DIR --uav 6
    infoswarm keys add    --fleet DIR --router 1 --router-host 192.168.20.1
    infoswarm keys revoke --fleet DIR --identity uav-3
    infoswarm keys zenoh  --fleet DIR --listen tls/0.0.0.0:7447 --connect tls/192.168.10.1:7447

``init`` and ``add`` print every file they write; ``init``, ``add`` and ``revoke`` also
rewrite the Zenoh configs (``<fleet>/zenoh/<identity>.json5``, the router's with the
access-control list) from the endpoints ``zenoh`` was last given (kept in
``<fleet>/zenoh/endpoints.json``). After a change, restart the router.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

DEFAULT_LISTEN = "tls/0.0.0.0:7447"
DEFAULT_CONNECT = "tls/127.0.0.1:7447"


def _uav_range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: UAV ids like 0-5 or 0,2,7") from None
        if not 0 <= a <= b <= 255:
            raise argparse.ArgumentTypeError(f"{part!r}: UAV ids are within 0..255")
        out.extend(range(a, b + 1))
    return out


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    init = sub.add_parser("init", help="a new fleet: CA, identities, MAVLink keys")
    init.add_argument("--uavs", type=_uav_range, required=True, help="UAV ids, e.g. 0-5")
    init.add_argument("--name", default="infoswarm fleet", help="the CA's name")
    init.add_argument(
        "--router-host", action="append", default=[], metavar="HOST",
        help="an address the companions dial the router at (its certificate names it; "
        "repeatable; localhost and 127.0.0.1 always)",
    )
    init.add_argument("--routers", type=int, default=1, metavar="K",
                      help="routers of the fleet (linked: router, router-1 .. router-<K-1>, "
                      "each certificate naming the --router-host addresses; default 1)")
    init.add_argument("--days", type=int, default=365, help="identities' validity, days")
    add = sub.add_parser("add", help="a new UAV (or a linked router) in an existing fleet")
    what = add.add_mutually_exclusive_group(required=True)
    what.add_argument("--uav", type=int)
    what.add_argument("--router", type=int, metavar="K",
                      help="a linked router's identity, router-<K> (K >= 1)")
    add.add_argument("--router-host", action="append", default=[], metavar="HOST",
                     help="with --router: an address its clients and the other routers dial "
                     "it at (repeatable; localhost and 127.0.0.1 always)")
    add.add_argument("--days", type=int, default=365)
    rev = sub.add_parser("revoke", help="remove an identity (a lost UAV) from the fleet")
    rev.add_argument("--identity", required=True, help="e.g. uav-3")
    prov = sub.add_parser("provision", help="give a UAV's autopilot its MAVLink signing key "
                          "(SETUP_SIGNING, over USB), then check it signs with it")
    prov.add_argument("--uav", type=int, required=True)
    prov.add_argument("--mavlink", required=True, metavar="URL",
                      help="the autopilot's link, e.g. /dev/ttyACM0 (USB) or udpout:HOST:PORT")
    prov.add_argument("--current-key", type=Path, default=None, metavar="FILE",
                      help="the key the autopilot has now (a rotation); default: it has none")
    prov.add_argument("--timeout", type=float, default=5.0, help="s to wait for each step")
    zen = sub.add_parser("zenoh", help="(re)write the Zenoh configs of every identity")
    zen.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                     help=f"the router's endpoints (default {DEFAULT_LISTEN})")
    zen.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                     help=f"where the clients dial the router (default {DEFAULT_CONNECT})")
    for p in (init, add):
        p.add_argument("--force", action="store_true", help="overwrite existing files")
    prov.add_argument("--fleet", type=Path, required=True, metavar="DIR")
    for p in (init, add, rev, zen):
        p.add_argument("--fleet", type=Path, required=True, metavar="DIR")
        p.add_argument("--install-dir", type=Path, default=None, metavar="DIR",
                       help="where the fleet directory is installed on the aircraft and the "
                       "ground station (the key paths in the Zenoh configs; default: --fleet)")


def _endpoints(fleet_root: Path, listen: list[str], connect: list[str],
               install_dir: Path | None) -> tuple[list[str], list[str], Path | None]:
    """The endpoints and install directory given, else those given last time (kept in
    ``<fleet>/zenoh/endpoints.json``), else the defaults."""
    path = fleet_root / "zenoh" / "endpoints.json"
    saved: dict[str, Any] = {}
    if path.exists():
        saved = json.loads(path.read_text())
    listen = listen or saved.get("listen", [DEFAULT_LISTEN])
    connect = connect or saved.get("connect", [DEFAULT_CONNECT])
    where = install_dir or (Path(saved["install_dir"]) if saved.get("install_dir") else None)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"listen": listen, "connect": connect,
                                "install_dir": str(where) if where else None}, indent=2) + "\n")
    return listen, connect, where


def run(args: argparse.Namespace) -> int:
    from infoswarm.fleetkeys import Fleet, add_router, add_uav, init, revoke
    from protocol.security import write_zenoh_configs

    fleet = Fleet(args.fleet)
    if args.action == "provision":
        return _provision(fleet, args)
    listen: list[str] = getattr(args, "listen", [])
    connect: list[str] = getattr(args, "connect", [])
    if args.action == "init":
        fleet, written = init(args.fleet, args.uavs, name=args.name,
                              router_hosts=("localhost", "127.0.0.1", *args.router_host),
                              routers=args.routers, days=args.days, force=args.force)
        paths = written.paths
    elif args.action == "add" and args.router is not None:
        paths = add_router(fleet, args.router,
                           hosts=("localhost", "127.0.0.1", *args.router_host),
                           days=args.days, force=args.force).paths
    elif args.action == "add":
        paths = add_uav(fleet, args.uav, days=args.days, force=args.force).paths
    elif args.action == "revoke":
        for p in revoke(fleet, args.identity):
            print(f"deleted {p}")
        print(f"{args.identity} is out of the fleet: restart the router with the new ACL; "
              "its certificate stays valid for TLS until it expires (Zenoh has no CRL), "
              "but it may do nothing. Re-key the fleet (keys init --force) to shut it out "
              "of TLS too.")
        paths = []
    else:
        paths = []
    listen, connect, where = _endpoints(fleet.root, listen, connect, args.install_dir)
    paths += write_zenoh_configs(fleet, listen, connect, install_dir=where)
    for p in paths:
        mode = p.stat().st_mode & 0o777
        print(f"wrote {p} ({mode:o})")
    return 0


def _provision(fleet: object, args: argparse.Namespace) -> int:
    from companion.link.provision import provision
    from infoswarm.fleetkeys import Fleet, read_mavlink_key

    assert isinstance(fleet, Fleet)
    current = read_mavlink_key(args.current_key) if args.current_key else None
    result = provision(args.mavlink, fleet.mavlink_key(args.uav), current_key=current,
                       timeout_s=args.timeout)
    print(f"uav-{args.uav} on {args.mavlink}: {result.detail}")
    return 0 if result.ok else 1
