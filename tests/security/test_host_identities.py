"""A secured fleet host (``infoswarm companions --fleet``): each companion of the host opens
its Zenoh session with its own UAV's identity, so the router's ACL holds one companion of a
host to its own UAV's keys exactly as it holds a companion alone on its aircraft.

A real ``infoswarm router`` process with the fleet's TLS and ACL; the host in this process,
its companions opened from the host's own command line (real MAVLink sockets, no vehicle
needed to open them).
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import pytest

from companion.host import FleetHost
from companion.host_cli import host_settings
from infoswarm.cli import build_parser
from infoswarm.fleetkeys import FleetKeysError
from protocol.channels import BoundedQueue
from protocol.encoding import encode
from protocol.keys import GCS, MissionKeys
from protocol.messages import Envelope, Header, UavState
from protocol.receive import Received
from protocol.security import DemoFleet
from protocol.testing import free_port, wait_for
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings
from sim_bridge.mock import free_port_block

from .conftest import TIMEOUT, Routers

KEYS = MissionKeys("hostsec")


def _host_args(fleet: DemoFleet, endpoint: str, uavs: list[int], base: int) -> list[str]:
    return ["companions", "--fleet", str(fleet.fleet.root),
            *(a for u in uavs for a in ("--uav", f"{u}:camera:udpin:127.0.0.1:{base + u}")),
            "--set", f"mission={KEYS.mission}", "--set", "zenoh.mode=client",
            "--set", f'zenoh.connect=["{endpoint}"]']


_boot = iter(range(1, 1 << 30))


def _state_of(uav_id: int, x: float) -> bytes:
    body = UavState(uav_id=uav_id, position=(x, 0.0, 5.0), velocity=(0.0, 0.0, 0.0),
                    yaw=0.0, stamp=time.time())
    header = Header(schema_version=1, sender=f"uav/{uav_id}", boot=f"{next(_boot):016x}",
                    seq=0, stamp=time.time())
    return encode(Envelope[UavState](header=header, body=body))


def test_a_hosted_companion_cannot_put_on_another_uavs_keys(
        routers: Routers, tmp_path: Path) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    fleet = DemoFleet.make(tmp_path / "fleet", [3, 4], endpoint)
    router = routers.start("router-host", endpoint, *fleet.router_args())
    base = free_port_block(8)
    args = build_parser().parse_args(_host_args(fleet, endpoint, [3, 4], base))
    settings = host_settings(args)
    host = FleetHost(settings)
    stop = threading.Event()
    gcs = Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint,),
                                       config_file=fleet.zenoh_config("gcs")), KEYS, GCS)
    states: BoundedQueue[Received[UavState]] = BoundedQueue(10_000)
    gcs.subscribe(KEYS.all_states, UavState, states.put)
    try:
        host.start(stop)
        assert host.failed == {} and [h.uav_id for h in host.hosted] == [3, 4]
        session3 = next(h.transport for h in host.hosted if h.uav_id == 3)
        # UAV 3's companion's own session, in the same process as UAV 4's, puts as UAV 4
        forged = _state_of(4, -99.0)
        session3.put_raw(KEYS.state(4), forged)
        session3.put_raw(KEYS.command_all, b'{"forged": "command"}')
        # then a genuine state of its own on the same link: it arrives
        marker = 3.25

        def own_arrived() -> bool:
            return any(r.body.uav_id == 3 and r.body.position[0] == marker
                       for r in states.drain())

        wait_for(own_arrived, TIMEOUT, every=lambda: session3.put_raw(
            KEYS.state(3), _state_of(3, marker)), poll_s=0.05)
        assert not any(r.body.position[0] == -99.0 for r in states.drain())
        for key in (KEYS.state(4), KEYS.command_all):
            router.log_shows(rf"CertCommonName\(uav-3\).*is unauthorized to Put \(ingress\) "
                             rf"on {re.escape(key)}\b")
        # and each companion of the host is known to the router by its own certificate
        for uav in (3, 4):
            router.log_shows(rf"CertCommonName\(uav-{uav}\)\+.* is authorized to "
                             rf"(Declare/Undeclare )?Liveliness Token \(ingress\) on "
                             rf"{re.escape(KEYS.alive_uav(uav))}\b")
        # and signs MAVLink with its own UAV's key
        assert all(h.companion.link.signing is not None for h in host.hosted)
        assert [s.mavlink.signing_key_file for s in settings] == [
            fleet.fleet.mavlink_key_path(3), fleet.fleet.mavlink_key_path(4)]
    finally:
        stop.set()
        host.join(timeout_s=15.0)
        gcs.close()


def test_a_host_refuses_a_uav_the_fleet_has_no_keys_for(tmp_path: Path) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    fleet = DemoFleet.make(tmp_path / "fleet", [3], endpoint)
    args = build_parser().parse_args(_host_args(fleet, endpoint, [3, 7], 20000))
    with pytest.raises(FleetKeysError, match="no keys for UAV 7"):
        host_settings(args)


def test_two_companions_of_a_host_may_not_share_an_identity(tmp_path: Path) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    fleet = DemoFleet.make(tmp_path / "fleet", [3, 4], endpoint)
    args = build_parser().parse_args(_host_args(fleet, endpoint, [3, 4], 20000))
    three, four = host_settings(args)
    twin = four.model_copy(update={"zenoh": three.zenoh})
    with pytest.raises(ValueError, match="its own Zenoh identity"):
        FleetHost([three, twin])
