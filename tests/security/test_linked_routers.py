"""Two linked routers of one fleet, each a real ``infoswarm router`` process with the fleet's
mutual TLS and access-control list: router B (``router-1``) dials router A (``router``).

What the demo needs to cross between them does (the plan, by its query and its put; the
commands; the states both ways; acks; liveliness tokens both ways), and the ACL still binds
every client at its own router: a UAV on B cannot put on another's keys, and a router that
dials A with a certificate that is not a router's has that certificate's rights, no more.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from companion.testing import Ground, make_plan
from companion.wire import MissionWire
from protocol.keys import GCS, OPERATOR, MissionKeys, uav_sender
from protocol.messages import Ack, AckResult, CommandKind, UavState
from protocol.security import DemoFleet
from protocol.testing import free_port, wait_for
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

from .conftest import TIMEOUT, RouterProcess, Routers, forged_envelope, next_marker, state_at

KEYS = MissionKeys("link")


@dataclass
class Linked:
    fleet: DemoFleet
    a: RouterProcess
    b: RouterProcess
    opened: list[Transport]

    def open(self, router: RouterProcess, identity: str, sender: str | None) -> Transport:
        t = Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(router.endpoint,),
                                         config_file=self.fleet.zenoh_config(identity)),
                           KEYS, sender)
        self.opened.append(t)
        return t


@pytest.fixture(scope="module")
def linked(routers: Routers) -> Iterator[Linked]:
    a_end, b_end = (f"tls/127.0.0.1:{free_port()}" for _ in range(2))
    fleet = DemoFleet.make(routers.root / "fleet", [3, 4], [a_end, b_end])
    a = routers.start("router-a", a_end, *fleet.router_args(0))
    b = routers.start("router-b", b_end, "--connect", a_end, *fleet.router_args(1))
    n = Linked(fleet, a, b, [])
    try:
        yield n
    finally:
        for t in reversed(n.opened):
            t.close()


def _heard(wire: MissionWire, uav_id: int, x: float) -> bool:
    got = wire.neighbour_states().get(uav_id)
    return got is not None and got.position[0] == x


def test_plan_commands_states_and_liveliness_cross(linked: Linked) -> None:
    ground = Ground(linked.open(linked.a, "gcs", GCS))  # the ground service on router A
    plan = make_plan([(0.0, 0.0, 4.0), (6.0, 0.0, 4.0)], [3, 4])
    ground.set_plan(plan)
    wire3 = MissionWire(linked.open(linked.b, "uav-3", uav_sender(3)), 3)  # on router B
    wire4 = MissionWire(linked.open(linked.a, "uav-4", uav_sender(4)), 4)  # on router A
    operator = linked.open(linked.b, "operator", OPERATOR)
    alive = operator.watch_alive(KEYS.all_alive, lambda change: None)
    try:
        # the plan's query from B is answered by the queryable on A
        got = wait_for(lambda: wire3.plan.get(), TIMEOUT)
        assert got.body.plan.plan_id == plan.plan_id
        wire3.follow_plan(plan)
        wire4.follow_plan(plan)
        # the ground's liveliness token on A is seen on B; the UAVs' tokens from both
        wait_for(lambda: wire3.ground_alive, TIMEOUT)
        wait_for(lambda: {KEYS.alive_gcs, KEYS.alive_uav(3), KEYS.alive_uav(4)}
                 <= set(alive.alive()), TIMEOUT)
        # neighbour states both ways, and UAV 3's (on B) to the ground (on A)
        wait_for(lambda: _heard(wire4, 3, 3.5) and ground.states.get("3") is not None,
                 TIMEOUT, every=lambda: wire3.publish_state(state_at(3, 3.5)), poll_s=0.05)
        wait_for(lambda: _heard(wire3, 4, 4.5), TIMEOUT,
                 every=lambda: wire4.publish_state(state_at(4, 4.5)), poll_s=0.05)
        # a command from A to the UAV on B, its acknowledgement back
        cid = ground.send(CommandKind.HOLD, 3)
        cmd = wait_for(lambda: next((c for c in wire3.commands.drain()
                                     if c.body.command_id == cid), None), TIMEOUT)
        assert cmd.header.sender == GCS
        wait_for(lambda: ground.acks.get(cid), TIMEOUT, every=lambda: wire3.publish_ack(
            Ack(command_id=cid, uav_id=3, result=AckResult.ACCEPTED)), poll_s=0.1)
        # a new plan put on A reaches B by its put
        plan2 = make_plan([(0.0, 0.0, 5.0), (6.0, 0.0, 5.0)], [3, 4]).model_copy(
            update={"plan_id": "p2"})
        ground.set_plan(plan2)
        wait_for(lambda: (p := wire3.plan.get()) is not None and p.body.plan.plan_id == "p2",
                 TIMEOUT)
        # each router held the other to its router identity's grants (A saw B's clients'
        # puts arrive as router-1's, B saw A's as router's), and no link fell to the
        # default deny
        linked.a.log_shows(rf"CertCommonName\(router-1\)\+.* is authorized to Put "
                           rf"\(ingress\) on {re.escape(KEYS.state(3))}\b")
        linked.b.log_shows(rf"CertCommonName\(router\)\+.* is authorized to Put "
                           rf"\(ingress\) on {re.escape(KEYS.command(3))}\b")
        # nothing the fleet's own members said was refused on the way
        for r in (linked.a, linked.b):
            text = r.log.read_text(errors="replace")
            refused = re.findall(r"CertCommonName\((router[-0-9]*)\)[^\n]*is unauthorized", text)
            assert refused == [], refused
    finally:
        alive.close()
        wire3.close()
        wire4.close()
        ground.close()


def test_a_uav_on_a_linked_router_cannot_speak_for_another(linked: Linked) -> None:
    wire4 = MissionWire(linked.open(linked.a, "uav-4", uav_sender(4)), 4)
    wire4.follow_plan(make_plan([(0.0, 0.0, 4.0), (6.0, 0.0, 4.0)], [3, 4]))
    uav3 = linked.open(linked.b, "uav-3", uav_sender(3))
    try:
        forged = forged_envelope("uav/4", state_at(4, -99.0))
        uav3.put_raw(KEYS.state(4), forged)
        uav3.put_raw(KEYS.command(4), b'{"forged": "command"}')
        # a genuine state of UAV 3 after the forgeries, on the same link, arrives on A
        marker = next_marker()
        wait_for(lambda: _heard(wire4, 3, marker), TIMEOUT,
                 every=lambda: uav3.put_raw(KEYS.state(3), forged_envelope("uav/3",
                                                                     state_at(3, marker))),
                 poll_s=0.05)
        assert 4 not in wire4.neighbour_states()
        assert wire4.commands.drain() == []
        # refused at B, its own router, before it reached the link
        for key in (KEYS.state(4), KEYS.command(4)):
            linked.b.log_shows(rf"CertCommonName\(uav-3\).*is unauthorized to Put "
                               rf"\(ingress\) on {re.escape(key)}\b")
    finally:
        wire4.close()


def test_a_router_with_a_uav_certificate_has_only_that_uavs_rights(
    linked: Linked, routers: Routers, tmp_path: Path
) -> None:
    """A rogue router (no ACL of its own, plain TCP to its clients) dials A with uav-4's
    certificate: A holds it to uav-4's grants. So a router identity is what lets a link
    carry the fleet's traffic, and a stolen UAV key does not make a router."""
    fleet = linked.fleet.fleet
    ident = fleet.identity("uav-4")
    rogue_end = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "rogue.json5"
    config.write_text(json.dumps({
        "mode": "router",
        "connect": {"endpoints": [linked.a.endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(fleet.ca_cert), "verify_name_on_connect": True,
            "enable_mtls": True,
            "connect_certificate": str(ident.cert), "connect_private_key": str(ident.key),
        }}},
    }))
    routers.start("rogue", rogue_end, "--config", str(config))
    ground = Ground(linked.open(linked.a, "gcs", GCS))
    wire3 = MissionWire(linked.open(linked.a, "uav-3", uav_sender(3)), 3)
    wire3.follow_plan(make_plan([(0.0, 0.0, 4.0), (6.0, 0.0, 4.0)], [3, 4]))
    intruder = Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(rogue_end,)),
                              KEYS, uav_sender(4))
    try:
        land = forged_envelope(GCS, {"command_id": "rogue", "kind": "land"})
        intruder.put_raw(KEYS.command_all, land)
        intruder.put_raw(KEYS.command(3), land)
        intruder.put_raw(KEYS.state(3), forged_envelope("uav/3", state_at(3, -7.0)))
        # what uav-4 may put does cross (the link is up), after the forgeries
        marker = next_marker()
        wait_for(lambda: _heard(wire3, 4, marker), TIMEOUT,
                 every=lambda: intruder.put_raw(KEYS.state(4), forged_envelope(
                     "uav/4", state_at(4, marker))), poll_s=0.05)
        assert wire3.commands.drain() == []
        got3 = wire3.neighbour_states().get(3)
        assert got3 is None or got3.position[0] != -7.0
        for key in (KEYS.command_all, KEYS.command(3), KEYS.state(3)):
            linked.a.log_shows(rf"CertCommonName\(uav-4\).*is unauthorized to Put "
                               rf"\(ingress\) on {re.escape(key)}\b")
    finally:
        intruder.close()
        wire3.close()
        ground.close()


def test_without_the_link_grants_nothing_crosses(routers: Routers, tmp_path: Path) -> None:
    """Why the routers have grants at all: the ACL applies on a router-to-router link as on
    a client's, so two default-deny routers whose ACLs name no router link up and pass
    nothing between them."""
    from protocol.security import router_config

    a_end, b_end = (f"tls/127.0.0.1:{free_port()}" for _ in range(2))
    demo = DemoFleet.make(tmp_path / "fleet", [3], [a_end, b_end])
    fleet = demo.fleet
    members = [i for i in fleet.identities() if not i.startswith("router")]
    configs = []
    for name, listen, connect in (("router", a_end, ()), ("router-1", b_end, (a_end,))):
        path = tmp_path / f"{name}-nolink.json5"
        path.write_text(json.dumps(router_config(fleet, [listen], identities=members,
                                                 identity=name, connect=connect)))
        configs.append(path)
    a = routers.start("nolink-a", a_end, "--config", str(configs[0]))
    b = routers.start("nolink-b", b_end, "--config", str(configs[1]))

    def gcs_on(router: RouterProcess) -> tuple[Transport, list[float]]:
        t = Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(router.endpoint,),
                                         config_file=demo.zenoh_config("gcs")), KEYS, GCS)
        got: list[float] = []
        t.subscribe(KEYS.all_states, UavState, lambda r: got.append(r.body.position[0]))
        return t, got

    (gcs_a, on_a), (gcs_b, on_b) = gcs_on(a), gcs_on(b)
    uav3 = Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(b_end,),
                                        config_file=demo.zenoh_config("uav-3")),
                          KEYS, uav_sender(3))
    try:
        # the link is up and refused whole: each router matched the other to no subject
        a.log_shows(r"did not match any configured ACL subject. Default permission `Deny`")
        b.log_shows(r"did not match any configured ACL subject. Default permission `Deny`")
        # 20 states arrive at the ground on B (their own router), none at the ground on A
        sent = iter(range(1, 1 << 20))
        wait_for(lambda: len(on_b) >= 20, TIMEOUT, every=lambda: uav3.put_raw(
            KEYS.state(3), forged_envelope("uav/3", state_at(3, float(next(sent))))), poll_s=0.05)
        assert on_a == []
    finally:
        for t in (uav3, gcs_b, gcs_a):
            t.close()
