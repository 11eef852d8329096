"""Intruders on the fleet's Zenoh network: a real ``infoswarm router`` process with the
fleet's TLS and access-control list, the companion's own wire (what its control loop reads)
and a ground session as clients, each with its identity.

Each intruder either cannot open a session (the refusal is the error the code gets, and
the router's log names it), or opens one and is denied by the ACL: what it puts never
reaches the companion's wire or the ground, while a legitimate message sent after it on
the same link does (so the test waits for something that arrives, never a fixed sleep),
and the router's log names the identity and the key it was refused.
"""

from __future__ import annotations

import datetime as dt
import json
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from companion.neighbours import NeighbourFeed
from companion.testing import make_plan
from companion.wire import MissionWire
from infoswarm.fleetkeys import Fleet, init, issue, revoke
from protocol.channels import BoundedQueue
from protocol.errors import TransportError
from protocol.keys import GCS, OPERATOR, MissionKeys, uav_sender
from protocol.messages import (
    Command,
    CommandKind,
    Detection,
    TargetEstimate,
    UavState,
    new_command_id,
)
from protocol.receive import Received
from protocol.security import DemoFleet, write_zenoh_configs
from protocol.testing import free_port, wait_for
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

from .conftest import RouterProcess, forged_envelope, next_marker, state_at

KEYS = MissionKeys("sec")
TIMEOUT = 15.0  # a loaded 2-core machine


@dataclass
class Net:
    root: Path
    fleet: DemoFleet
    endpoint: str
    router: RouterProcess
    opened: list[Transport]

    def settings(self, config: Path | None) -> ZenohSettings:
        return ZenohSettings(mode=ZenohMode.CLIENT, connect=(self.endpoint,), config_file=config)

    def open(self, identity: str, sender: str | None) -> Transport:
        t = Transport.open(self.settings(self.fleet.zenoh_config(identity)), KEYS, sender)
        self.opened.append(t)
        return t

    def log_shows(self, pattern: str, timeout: float = TIMEOUT) -> str:
        return self.router.log_shows(pattern, timeout)


@pytest.fixture(scope="module")
def net(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Net]:
    root = tmp_path_factory.mktemp("fleet")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    demo = DemoFleet.make(root / "fleet", [3, 4, 5], endpoint)
    fleet = demo.fleet
    # a lost UAV: keep a copy of its identity, then revoke it (it leaves the ACL)
    shutil.copytree(fleet.identity("uav-5").cert.parent, root / "lost-uav-5")
    revoke(fleet, "uav-5")
    write_zenoh_configs(fleet, [endpoint], [endpoint])
    # an expired identity under the fleet's own CA
    expired = Fleet(root / "expired")
    shutil.copytree(fleet.root / "ca", expired.root / "ca")
    issue(expired, "uav-4", days=1, not_before=dt.datetime.now(dt.UTC) - dt.timedelta(days=3))
    # a whole other fleet (another CA) with a uav-3 of its own
    init(root / "other", [3])
    log = root / "router.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "infoswarm.cli", "router", "--config",
             str(demo.zenoh_config("router")), "--listen", endpoint, "--log-acl"],
            stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        )
    n = Net(root, demo, endpoint, RouterProcess(endpoint, log, proc), [])
    try:
        n.router.wait_listening()
        yield n
    finally:
        for t in reversed(n.opened):
            t.close()
        n.router.stop()


def _client_config(root: Path, name: str, ca: Path, cert_dir: Path | None) -> Path:
    """A Zenoh config for an intruder: a root CA and maybe a certificate and key."""
    import json

    tls: dict[str, object] = {"root_ca_certificate": str(ca), "verify_name_on_connect": True,
                              "enable_mtls": True}
    if cert_dir is not None:
        tls |= {"connect_certificate": str(cert_dir / "cert.pem"),
                "connect_private_key": str(cert_dir / "key.pem")}
    path = root / f"{name}.json5"
    path.write_text(json.dumps({"mode": "client", "transport": {"link": {"tls": tls}}}))
    return path


def _refused(net: Net, config: Path | None, endpoint: str | None = None) -> TransportError:
    settings = ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint or net.endpoint,),
                             config_file=config)
    with pytest.raises(TransportError) as info:
        t = Transport.open(settings, KEYS, uav_sender(3))
        net.opened.append(t)  # closed by the fixture if, wrongly, it opened
    return info.value


# ---- who cannot even join ---------------------------------------------------------------


def test_no_certificate_and_plain_tcp_are_refused(net: Net) -> None:
    nocert = _client_config(net.root, "nocert", net.fleet.fleet.ca_cert, None)
    _refused(net, nocert)
    net.log_shows(r"WARN.*zenoh_link_tls.*tls handshake eof")
    _refused(net, None, endpoint=net.endpoint.replace("tls/", "tcp/"))
    net.log_shows(r"WARN.*zenoh_link_tls.*received corrupt message of type InvalidContentType")


def test_a_certificate_of_another_ca_is_refused(net: Net) -> None:
    other = Fleet(net.root / "other")
    # its own CA as root: the router's certificate is not one it trusts, nor its to the router
    _refused(net, _client_config(net.root, "other-own", other.ca_cert,
                                 other.identity("uav-3").cert.parent))
    net.log_shows(r"zenoh_link_tls.*received fatal alert: UnknownCA")
    # the fleet's CA as root: the router now refuses the client's certificate
    _refused(net, _client_config(net.root, "other-fleetroot", net.fleet.fleet.ca_cert,
                                 other.identity("uav-3").cert.parent))
    net.log_shows(r"zenoh_link_tls.*invalid peer certificate: UnknownIssuer")


def test_an_expired_certificate_is_refused(net: Net) -> None:
    expired = Fleet(net.root / "expired")
    _refused(net, _client_config(net.root, "expired", net.fleet.fleet.ca_cert,
                                 expired.identity("uav-4").cert.parent))
    net.log_shows(r"zenoh_link_tls.*invalid peer certificate: certificate expired")


# ---- who joins, and may not say what it says --------------------------------------------


@dataclass
class Scene:
    wire: MissionWire  # UAV 4's companion wire: what its control loop reads
    ground_states: BoundedQueue[Received[UavState]]
    ground_targets: BoundedQueue[Received[TargetEstimate]]


@pytest.fixture(scope="module")
def scene(net: Net) -> Iterator[Scene]:
    wire = MissionWire(net.open("uav-4", uav_sender(4)), 4)
    # UAV 4 takes its graph neighbours' states directly: 3 and 5 are, in a complete graph
    wire.follow_plan(make_plan([(0.0, 0.0, 0.0), (4.0, 0.0, 0.0), (8.0, 0.0, 0.0)],
                               [3, 4, 5]))
    gcs = net.open("gcs", GCS)
    states: BoundedQueue[Received[UavState]] = BoundedQueue(10_000)
    targets: BoundedQueue[Received[TargetEstimate]] = BoundedQueue(10_000)
    gcs.subscribe(KEYS.all_states, UavState, states.put)
    gcs.subscribe(KEYS.sim_truth, TargetEstimate, targets.put)
    try:
        yield Scene(wire, states, targets)
    finally:
        wire.close()


def _legit_state_arrives(intruder: Transport, uav_id: int, scene: Scene) -> None:
    """Put a genuine state of ``uav_id`` until UAV 4's wire has it: everything the intruder
    put before on this link has been through the router by then."""
    marker = next_marker()
    payload = forged_envelope(uav_sender(uav_id), state_at(uav_id, marker))

    def arrived() -> bool:
        got = scene.wire.neighbour_states().get(uav_id)
        return got is not None and got.position[0] == marker

    wait_for(arrived, TIMEOUT, every=lambda: intruder.put_raw(KEYS.state(uav_id), payload),
             poll_s=0.05)


def _commands(wire: MissionWire) -> list[Received[Command]]:
    return wire.commands.drain()


def test_a_valid_uav_cannot_speak_for_another_nor_for_the_ground(net: Net, scene: Scene) -> None:
    uav3 = net.open("uav-3", uav_sender(3))
    plan_before = scene.wire.plan.version
    _legit_state_arrives(uav3, 3, scene)  # the path works: uav-3 on its own key
    scene.ground_states.drain()
    _commands(scene.wire)
    # forged to pass every receive rule: the sender written is the one the key wants
    uav3.put_raw(KEYS.state(4), forged_envelope("uav/4", state_at(4, -99.0)))
    land = Command(command_id=new_command_id(), kind=CommandKind.LAND)
    uav3.put_raw(KEYS.command_all, forged_envelope(GCS, land))
    uav3.put_raw(KEYS.command(4), forged_envelope(GCS, land.model_copy(update={"uav_id": 4})))
    uav3.put_raw(KEYS.plan, b'{"not": "even a plan"}')
    _legit_state_arrives(uav3, 3, scene)  # after the forgeries, on the same link
    assert _commands(scene.wire) == []
    assert scene.wire.plan.version == plan_before
    assert 4 not in scene.wire.neighbour_states()
    assert all(r.body.uav_id == 3 for r in scene.ground_states.drain())
    # refused at the router, never judged by the receive rules (the only drops there are
    # the copies of the genuine state this test put again until one arrived)
    assert set(scene.wire.dropped()) <= {"dropped.state.replayed"}
    for key in (KEYS.state(4), KEYS.command_all, KEYS.command(4), KEYS.plan):
        net.log_shows(rf"CertCommonName\(uav-3\).*is unauthorized to Put \(ingress\) on "
                      rf"{re.escape(key)}\b")


def test_a_valid_operator_cannot_put_a_plan_or_a_target(net: Net, scene: Scene) -> None:
    op = net.open("operator", OPERATOR)
    plan_before = scene.wire.plan.version
    _commands(scene.wire)
    op.put_raw(KEYS.plan, b'{"forged": "plan"}')
    op.put_raw(KEYS.target, b'{"forged": "target"}')
    op.put_raw(KEYS.sim_truth, forged_envelope("sim", TargetEstimate(
        position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), stamp=time.time())))
    # an operator's command is its right: it arrives (after the forgeries, same link)
    hold = Command(command_id=new_command_id(), kind=CommandKind.HOLD, uav_id=4)
    got: list[Received[Command]] = []

    def hold_arrived() -> bool:
        got.extend(_commands(scene.wire))
        return any(c.body.command_id == hold.command_id for c in got)

    wait_for(hold_arrived, TIMEOUT, every=lambda: op.put_raw(
        KEYS.command(4), forged_envelope(OPERATOR, hold)), poll_s=0.1)
    assert scene.wire.plan.version == plan_before
    assert scene.ground_targets.drain() == []
    assert {c.header.sender for c in got} == {OPERATOR}
    for key in (KEYS.plan, KEYS.target, KEYS.sim_truth):
        net.log_shows(rf"CertCommonName\(operator\).*is unauthorized to Put \(ingress\) on "
                      rf"{re.escape(key)}\b")


def test_a_revoked_uav_joins_but_may_do_nothing(net: Net, scene: Scene) -> None:
    lost = _client_config(net.root, "lost", net.fleet.fleet.ca_cert, net.root / "lost-uav-5")
    t = Transport.open(net.settings(lost), KEYS, uav_sender(5))
    net.opened.append(t)
    land = Command(command_id=new_command_id(), kind=CommandKind.LAND)
    t.put_raw(KEYS.state(5), forged_envelope("uav/5", state_at(5, 5.0)))
    t.put_raw(KEYS.command_all, forged_envelope(GCS, land))
    # TLS passed (its certificate is still the fleet CA's), and the router says it matched no
    # subject: default deny on everything of that session
    net.log_shows(rf"{t.zid} did not match any configured ACL subject. Default permission "
                  r"`Deny` will be applied")
    _legit_state_arrives(net.open("uav-3", uav_sender(3)), 3, scene)
    assert 5 not in scene.wire.neighbour_states()
    assert land.command_id not in {c.body.command_id for c in _commands(scene.wire)}


# ---- and everything the fleet's own processes say is delivered --------------------------


def test_the_grounds_swarm_picture_reaches_a_companion(net: Net, scene: Scene) -> None:
    """UAV 4 hears the UAVs outside its graph from the ground's swarm picture, which its
    separation keeping needs (companion/neighbours.py): allowed through the ACL like every
    other subscription (it was not, and in a secured fault drill two UAVs that were not
    graph neighbours flew to 1.8 m of each other)."""
    from gcs.picture import SwarmPicturePublisher

    gcs = net.open("gcs", GCS)
    picture = SwarmPicturePublisher(gcs, 50.0)

    def put() -> None:
        picture.note(state_at(7, 1.5))
        picture.publish_due(time.time())

    try:
        wait_for(lambda: 7 in scene.wire.neighbour_states(), TIMEOUT, every=put, poll_s=0.05)
        assert scene.wire.intake()["intake.pictures"] > 0
    finally:
        picture.close()
        gcs.close()


def test_a_uavs_beacon_reaches_the_others_and_only_its_own(net: Net, scene: Scene) -> None:
    """Without the ground (and its picture) the UAVs hear each other from their beacons
    (companion/neighbours.py): UAV 3's reaches UAV 4 through the ACL; UAV 3 may not put
    one for another UAV."""
    uav3 = NeighbourFeed(net.open("uav-3", uav_sender(3)), 3)
    try:
        before = scene.wire.intake().get("intake.beacons", 0)
        marker = next_marker()
        wait_for(lambda: (s := scene.wire.neighbour_states().get(3)) is not None
                 and s.position[0] == marker, TIMEOUT,
                 every=lambda: uav3.beacon_due(state_at(3, marker)), poll_s=0.05)
        assert scene.wire.intake()["intake.beacons"] > before
        forged = net.open("uav-3", uav_sender(3))
        forged.put_raw(KEYS.beacon(5), forged_envelope("uav/5", state_at(5, 3.0)))
        net.log_shows(rf"CertCommonName\(uav-3\).*is unauthorized to Put \(ingress\) on "
                      rf"{re.escape(KEYS.beacon(5))}\b")
        assert 5 not in scene.wire.neighbour_states()
    finally:
        uav3.close()


class _FleetNetwork:
    """What :mod:`companion.testing` asks of a network, against this module's router
    process: sessions with the identity of the sender they speak as."""

    def __init__(self, net: Net) -> None:
        self._net = net
        self.fleet = net.fleet

    def settings_of(self, sender: str | None) -> ZenohSettings:
        return self._net.settings(self.fleet.zenoh_config((sender or "operator").replace("/", "-")))

    def client(self, sender: str | None, clock: object = None) -> Transport:
        return self._net.open((sender or "operator").replace("/", "-"), sender)


def test_a_secured_companion_flies_its_whole_wire(net: Net) -> None:
    """The companion daemon with TLS and a signed MAVLink link to a signing mock: its
    status, state and acks reach the ground and the operator, the ground's plan (fetched
    and put), target and commands reach it, the simulator's truth reaches the ground, and
    every liveliness token is seen: each subscription of the project, through the ACL."""
    from companion.testing import Ground, RunningCompanion, companion_settings, make_plan
    from sim_bridge.mock import MockFleet, MockSettings, free_port_block
    from sim_bridge.mock.messages import Drop

    key_file = net.fleet.fleet.mavlink_key_path(3)
    mock_settings = MockSettings.model_validate(
        {"signing": {"key_hex": key_file.read_text().strip()}})
    port = free_port_block(1)
    ground = Ground(net.open("gcs", GCS))
    ground.set_plan(make_plan([(0.0, -8.0, 0.0)], [3]))
    truth: BoundedQueue[Received[TargetEstimate]] = BoundedQueue(100)
    ground.transport.subscribe(KEYS.sim_truth, TargetEstimate, truth.put)
    operator = net.open("operator", OPERATOR)
    seen_alive = operator.watch_alive(KEYS.all_alive, lambda change: None)
    op_states: BoundedQueue[Received[UavState]] = BoundedQueue(1000)
    operator.subscribe(KEYS.all_states, UavState, op_states.put)
    sim = net.open("sim", "sim")
    truth_pub = sim.publisher(KEYS.sim_truth, TargetEstimate)
    sensors = net.open("sim", None)  # the mock's simulated sensors read the truth
    sensed: BoundedQueue[Received[TargetEstimate]] = BoundedQueue(100)
    sensors.subscribe(KEYS.sim_truth, TargetEstimate, sensed.put)
    with MockFleet.start(count=1, base_port=port, settings=mock_settings) as fleet:
        network = _FleetNetwork(net)
        detector_port = free_port_block(1)
        settings = companion_settings(  # type: ignore[arg-type]
            3, port, network, mission=KEYS.mission,
            detections={"enabled": True, "udp_port": detector_port})
        detections: BoundedQueue[Received[Detection]] = BoundedQueue(1000)
        ground.transport.subscribe(KEYS.all_detections, Detection, detections.put)
        detector = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        def detect() -> None:
            detector.sendto(json.dumps({"v": 1, "exposure_unix": time.time() - 0.005,
                                        "measurement": {"kind": "camera", "u_px": 640.0,
                                                        "v_px": 360.0, "covariance": [
                                                            [6.0, 0.0], [0.0, 6.0]]}}).encode(),
                            ("127.0.0.1", detector_port))
        assert settings.mavlink.signing_key_file == key_file
        companion = RunningCompanion(settings, network)  # type: ignore[arg-type]
        try:
            status = wait_for(lambda: (s := ground.status(3)) is not None
                              and s.plan_id == "p1" and s.link_age_s is not None
                              and s.link_age_s < 1.0 and s, 30.0)
            assert status.uav_id == 3
            ack = ground.command(CommandKind.HOLD, 3, timeout=TIMEOUT)
            assert ack.uav_id == 3
            wait_for(lambda: len(op_states), TIMEOUT)
            wait_for(lambda: {KEYS.alive_gcs, KEYS.alive_uav(3)} <= set(seen_alive.alive()),
                     TIMEOUT)
            wait_for(lambda: len(truth) and len(sensed), TIMEOUT,
                     every=lambda: truth_pub.put(TargetEstimate(
                         position=(1.0, 2.0, 3.0), velocity=(0.0, 0.0, 0.0),
                         stamp=time.time())), poll_s=0.1)
            assert ground.states.get("3") is not None
            wait_for(lambda: len(detections), TIMEOUT, every=detect, poll_s=0.05)
            # the link is signed both ways and nothing was refused on either side
            link = companion.link
            assert link.signing is not None and link.signing.accepted > 0
            assert link.signing.refusals() == {}
            drops = fleet.endpoints[0].drops
            assert drops[Drop.UNSIGNED] == drops[Drop.BAD_SIGNATURE] == 0
            assert fleet.endpoints[0].received["COMMAND_LONG"] > 0, fleet.endpoints[0].received
        finally:
            companion.stop()
            ground.close()
            detector.close()
