"""A ground side and companions on one machine, for tests, drills and benchmarks.

The Zenoh network is the fleet's: a router (as ``infoswarm router`` runs it) with the
ground side and every companion as clients, all on 127.0.0.1 with free ports
(:class:`Network`). :class:`Ground` plays the ground service with the protocol's own
transport: the plan (and its queryable), the target estimate, commands and their acks,
the UAVs' states and statuses, the ground's liveliness. :class:`RunningCompanion` runs the
real daemon loop on a thread of this process. Whoever opens one closes it (``close``,
``stop``), failed test or not.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from companion.daemon import Companion
from companion.link.arrival import ArrivalStamps
from companion.link.mavlink import MavlinkLink
from companion.sensing.wiring import open_detections
from companion.settings import CompanionSettings
from companion.wire import MissionWire
from infoswarm.domain.plan import Plan, PlanFigures, Sensor, Slot
from protocol.channels import LatestByKey
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import (
    Ack,
    Command,
    CommandKind,
    GeodeticOrigin,
    PlanMessage,
    TargetEstimate,
    UavState,
    UavStatus,
    new_command_id,
)
from protocol.receive import Received
from protocol.security import DemoFleet
from protocol.testing import LoopbackNet, wait_for
from protocol.transport import Qos, Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

if TYPE_CHECKING:
    from sim_bridge.mock import MockFleet

KEYS = MissionKeys("ctest")
ORIGIN = GeodeticOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)  # = mock's home
Vec3 = tuple[float, float, float]
FIGURES = PlanFigures(
    logdet_f=0.0, objective_j=0.0, gamma=0.0, sinr_mean_db=0.0, sinr_min_db=0.0,
    sinr_floor_met=True,
)


def make_plan(
    offsets: list[Vec3], uav_ids: list[int], plan_id: str = "p1", complete: bool = True
) -> Plan:
    """Slots at ``offsets`` from the target, slot i flown by ``uav_ids[i]``, slot 0 leading;
    the graph complete, or a chain."""
    m = len(offsets)
    edges = [(i, j) for i in range(m) for j in range(i + 1, m)] if complete else [
        (i, i + 1) for i in range(m - 1)]
    return Plan(
        plan_id=plan_id, created_unix=time.time(), variant="test", target=(0.0, 0.0, 0.0),
        slots=tuple(
            Slot(index=i, sensor=Sensor.CAMERA, offset=o, uav_id=u)
            for i, (o, u) in enumerate(zip(offsets, uav_ids, strict=True))
        ),
        edges=tuple(edges), leader=0, figures=FIGURES,
    )


FleetFactory = Callable[..., "MockFleet"]
"""The tests' ``fleets`` fixture: ``fleets(n, **kw)`` starts ``n`` mock vehicles."""

TargetPath = Callable[[float], tuple[Vec3, Vec3]]
"""Seconds since the feed started -> (position, velocity) of the target."""


def still(p: Vec3) -> TargetPath:
    return lambda t: (p, (0.0, 0.0, 0.0))


def moving(p0: Vec3, v: Vec3) -> TargetPath:
    return lambda t: ((p0[0] + v[0] * t, p0[1] + v[1] * t, p0[2] + v[2] * t), v)


@contextmanager
def picture_of(transport: Transport, uav_id: int, where: list[Vec3]) -> Iterator[None]:
    """The ground's swarm picture (``gcs.picture``, on the ground's ``transport``) holding
    UAV ``uav_id`` hovering at ``where[0]`` (a test may change it), every 50 ms while the
    block runs."""
    from gcs.picture import SwarmPicturePublisher  # the ground's: only this helper needs it

    picture = SwarmPicturePublisher(transport, rate_hz=10.0)
    stop = threading.Event()

    def publish() -> None:
        while not stop.wait(0.05):
            now = time.time()
            picture.note(UavState(uav_id=uav_id, position=where[0], velocity=(0.0, 0.0, 0.0),
                                  yaw=0.0, stamp=now))
            picture.publish_due(now)

    feeder = threading.Thread(target=publish, daemon=True)
    feeder.start()
    try:
        yield
    finally:
        stop.set()
        feeder.join(2.0)
        picture.close()


@dataclass
class Ground:
    """The test's ground service: plan (and its queryable), target, commands, liveliness."""

    transport: Transport
    acks: dict[str, Ack] = field(default_factory=dict)
    statuses: LatestByKey[Received[UavStatus]] = field(default_factory=LatestByKey)
    states: LatestByKey[Received[UavState]] = field(default_factory=LatestByKey)
    _closers: list[Any] = field(default_factory=list)
    _feed_stop: threading.Event = field(default_factory=threading.Event)
    _feed: threading.Thread | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.target_now: Callable[[], Vec3] = lambda: (0.0, 0.0, 0.0)
        t, k = self.transport, self.transport.keys
        self.plans = t.serve_plan()
        self.target_pub = t.publisher(k.target, TargetEstimate, Qos.CONTROL)
        self.cmd_all = t.publisher(k.command_all, Command, Qos.CONTROL)
        self._cmd: dict[int, Any] = {}
        self.token = t.declare_alive(k.alive_gcs)
        self._closers += [
            self.plans, self.target_pub, self.cmd_all, self.token,
            t.subscribe(k.all_acks, Ack, self._on_ack),
            t.subscribe(k.all_statuses, UavStatus,
                        lambda r: self.statuses.put(str(r.body.uav_id), r)),
            t.subscribe(k.all_states, UavState,
                        lambda r: self.states.put(str(r.body.uav_id), r)),
        ]

    def _on_ack(self, received: Received[Ack]) -> None:
        with self._lock:
            self.acks[received.body.command_id] = received.body

    # ---- what the ground says -----------------------------------------------------------

    def set_plan(self, plan: Plan) -> None:
        self.plans.set(PlanMessage(plan=plan, origin=ORIGIN))

    def feed_target(self, path: TargetPath, rate_hz: float = 20.0) -> None:
        """Publish the target from ``path`` at ``rate_hz`` until :meth:`stop_target`."""
        self.stop_target()
        self._feed_stop = threading.Event()
        t0 = time.time()
        self.target_now = lambda: path(time.time() - t0)[0]

        def loop(stop: threading.Event) -> None:
            while not stop.wait(1.0 / rate_hz):
                now = time.time()
                p, v = path(now - t0)
                self.target_pub.put(TargetEstimate(position=p, velocity=v, stamp=now))

        self._feed = threading.Thread(target=loop, args=(self._feed_stop,), daemon=True)
        self._feed.start()

    def stop_target(self) -> None:
        self._feed_stop.set()
        if self._feed is not None:
            self._feed.join(timeout=2.0)
            self._feed = None

    def send(
        self, kind: CommandKind, uav_id: int | None = None, command_id: str | None = None,
        **kw: Any,
    ) -> str:
        """Send a command (a fresh id unless ``command_id`` repeats one); its id."""
        cid = command_id or new_command_id()
        cmd = Command(command_id=cid, kind=kind, uav_id=uav_id, **kw)
        if uav_id is None:
            self.cmd_all.put(cmd)
        else:
            if uav_id not in self._cmd:
                pub = self.transport.publisher(self.transport.keys.command(uav_id), Command)
                self._cmd[uav_id] = pub
                self._closers.append(pub)
            self._cmd[uav_id].put(cmd)
        return cmd.command_id

    def command(self, kind: CommandKind, uav_id: int, timeout: float = 5.0, **kw: Any) -> Ack:
        """Send a command and wait for its acknowledgement."""
        cid = self.send(kind, uav_id, **kw)
        return wait_for(lambda: self.acks.get(cid), timeout)

    # ---- what the ground sees -----------------------------------------------------------

    def status(self, uav_id: int) -> UavStatus | None:
        r = self.statuses.get(str(uav_id))
        return r.body if r is not None else None

    def close(self) -> None:
        self.stop_target()
        for c in reversed(self._closers):
            c.close()


class Network:
    """A router and its clients on loopback; with a ``fleet``, over its mutual TLS and
    access-control list (each client with the identity of the sender it speaks as)."""

    def __init__(self, fleet: DemoFleet | None = None) -> None:
        self.net = LoopbackNet(KEYS)
        self.fleet = fleet
        if fleet is None:
            self.router = self.net.listener(None, mode=ZenohMode.ROUTER)
        else:
            self.net.endpoint = self.net.endpoint.replace("tcp/", "tls/", 1)
            self.router = self.net.open(ZenohSettings(
                mode=ZenohMode.ROUTER, listen=(self.net.endpoint,),
                config_file=fleet.zenoh_config("router")), None)
        self.grounds: list[Ground] = []

    def settings_of(self, sender: str | None) -> ZenohSettings:
        """A client's settings; with a fleet, the keys of ``sender`` (None: the operator's)."""
        config = None
        if self.fleet is not None:
            config = self.fleet.zenoh_config(
                "operator" if sender is None else sender.replace("/", "-"))
        return ZenohSettings(mode=ZenohMode.CLIENT, connect=(self.net.endpoint,),
                             config_file=config)

    @property
    def client_settings(self) -> ZenohSettings:
        return self.settings_of(GCS)

    def ground(self) -> Ground:
        g = Ground(self.net.open(self.client_settings, GCS))
        self.grounds.append(g)
        return g

    def client(self, sender: str | None, clock: Callable[[], float] = time.time) -> Transport:
        return self.net.open(self.settings_of(sender), sender, clock)

    def close(self) -> None:
        for g in self.grounds:
            g.close()
        self.net.close_all()


def companion_settings(
    uav_id: int, port: int, network: Network, **sections: Any
) -> CompanionSettings:
    """Settings of a test companion; ``sections`` override whole tables or fields."""
    data: dict[str, Any] = {
        "uav_id": uav_id,
        "sensor": "camera",
        "mission": KEYS.mission,
        "zenoh": network.settings_of(uav_sender(uav_id)).model_dump(mode="json"),
        "mavlink": {"url": f"udpin:127.0.0.1:{port}"} if network.fleet is None else {
            "url": f"udpin:127.0.0.1:{port}",
            "signing_key_file": str(network.fleet.fleet.mavlink_key_path(uav_id)),
        },
        "origin": ORIGIN.model_dump(),
    }
    for name, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(name), dict):
            data[name] = {**data[name], **value}
        else:
            data[name] = value
    return CompanionSettings.model_validate(data)


class RunningCompanion:
    """A companion daemon on its own thread (the real loop), in this process."""

    def __init__(self, settings: CompanionSettings, network: Network,
                 clock: Callable[[], float] = time.time) -> None:
        """``clock``: the companion computer's wall clock (a test may set it off)."""
        self.settings = settings
        self.transport = network.client(uav_sender(settings.uav_id), clock)
        self.wire = MissionWire(self.transport, settings.uav_id, settings.rates.beacon_hz)
        self.link = MavlinkLink(settings.mavlink, telemetry_hz=settings.control.rate_hz)
        self.link.connect(receive_thread=False)  # the daemon's loop reads
        detections = (open_detections(settings, self.transport)
                      if settings.detections.enabled else None)
        self.daemon = Companion(settings, self.link, self.wire, detections=detections,
                                wall=self.transport.clock)
        self.errors: list[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"uav {settings.uav_id}")
        self._thread.start()

    def _run(self) -> None:
        try:
            self.daemon.run(self._stop)
        except BaseException as exc:  # surfaced by the test through .errors
            self.errors.append(exc)
            raise

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self) -> None:
        """SIGTERM's path: hold if flying, close link and wire; then close the session."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.link.close()
        self.transport.close()


def settle(
    error: Callable[[], float], tol: float, hold_s: float, timeout_s: float
) -> list[float]:
    """Wait until ``error()`` stays below ``tol`` for ``hold_s`` (wall) seconds; the errors
    sampled over that hold. TimeoutError (with the last error) if it does not within
    ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    held: list[float] = []
    since: float | None = None
    while True:
        now = time.monotonic()
        e = error()
        if e < tol:
            since = now if since is None else since
            held.append(e)
            if now - since >= hold_s:
                return held
        else:
            since, held = None, []
        if now > deadline:
            raise TimeoutError(f"error {e:.3f} not below {tol} for {hold_s} s in {timeout_s} s")
        time.sleep(0.02)


@contextmanager
def kernel_stamping(timeout_s: float = 10.0) -> Iterator[None]:
    """Hold Linux's receive stamping on for the block, as it is on an aircraft's running
    companion (:mod:`companion.link.arrival`): a socket of its own asks for stamps and waits
    until a datagram left 20 ms in it is stamped at its arrival. The kernel turns stamping
    on a moment after the first socket asks (``net_enable_timestamp`` defers it to a work
    item while no other socket has it on), and a datagram of that moment is stamped when it
    is asked for, as if read the instant it came: a test's first datagram would be. While
    this socket holds it, a new socket's stamping is on at once."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rx.bind(("127.0.0.1", 0))
        tx.connect(rx.getsockname())
        stamps = ArrivalStamps()
        stamps.enable(rx.fileno())
        deadline = time.monotonic() + timeout_s
        while True:
            tx.send(b"probe")
            time.sleep(0.02)
            rx.recv(16)
            read_at = time.monotonic()
            if read_at - stamps.arrived(rx.fileno(), read_at) >= 0.015:
                break
            if read_at > deadline:
                raise TimeoutError(f"the kernel did not stamp datagrams within {timeout_s} s")
        yield
    finally:
        rx.close()
        tx.close()
