"""The console against a real ground service: Zenoh sessions on loopback, a companion's
stand-in on the wire (it says who it is, reports, and answers commands), the console's
server on a free port. Everything closed even when a test fails."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gcs.console.live import LiveConsole
from gcs.console.settings import ConsoleSettings
from gcs.missionlog import MissionLog
from gcs.service import GroundService
from gcs.settings import GroundSettings
from protocol.keys import GCS, OPERATOR, MissionKeys, uav_sender
from protocol.messages import (
    Ack,
    AckResult,
    Command,
    Lifecycle,
    UavState,
    UavStatus,
)
from protocol.receive import Received
from protocol.testing import LoopbackNet
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode

KEYS = MissionKeys("console")
TOKEN = "test-operator-token-0123456789"


@dataclass
class StandIn:
    """UAV ``uav_id`` on the wire: alive, states and statuses, acks every command."""

    transport: Transport
    uav_id: int
    commands: list[Command] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        t, k = self.transport, self.transport.keys
        self._ack = t.publisher(k.ack(self.uav_id), Ack)
        self._state = t.publisher(k.state(self.uav_id), UavState)
        self._status = t.publisher(k.status(self.uav_id), UavStatus)
        t.subscribe(k.command(self.uav_id), Command, self._on_command)
        t.subscribe(k.command_all, Command, self._on_command)
        t.declare_alive(k.alive_uav(self.uav_id))

    def _on_command(self, msg: Received[Command]) -> None:
        with self.lock:
            self.commands.append(msg.body)
        self._ack.put(Ack(command_id=msg.body.command_id, uav_id=self.uav_id,
                          result=AckResult.ACCEPTED))

    def report(self, x: float) -> None:
        now = time.time()
        self._state.put(UavState(uav_id=self.uav_id, position=(x, 2.0, 10.0),
                                 velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=now))
        self._status.put(UavStatus(uav_id=self.uav_id, lifecycle=Lifecycle.HOLDING,
                                   mode="hold", armed=True, link_age_s=0.1))

    def seen(self) -> list[Command]:
        with self.lock:
            return list(self.commands)


@dataclass
class Rig:
    service: GroundService
    console: LiveConsole
    uav: StandIn
    stop: threading.Event
    ticks: list[float]
    endpoint: str  # the router's

    @property
    def base(self) -> str:
        return self.console.url.rstrip("/")


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    net = LoopbackNet(KEYS)
    stop = threading.Event()
    loop: threading.Thread | None = None
    console: LiveConsole | None = None
    service: GroundService | None = None
    mlog = MissionLog(tmp_path / "mission.jsonl")
    try:
        net.listener(None, mode=ZenohMode.ROUTER)  # the ground station's router
        gcs_t = net.connector(GCS, mode=ZenohMode.CLIENT)
        uav = StandIn(net.connector(uav_sender(1), mode=ZenohMode.CLIENT), 1)
        service = GroundService(GroundSettings(mission=KEYS.mission), gcs_t, mlog)
        service.start()
        console = LiveConsole(ConsoleSettings(port=0, token=TOKEN, command_wait_s=3.0),
                              net.connector(OPERATOR, mode=ZenohMode.CLIENT)).start()
        ticks: list[float] = []
        svc, con = service, console

        def mission_loop() -> None:  # the runner's loop: tick, then the observers
            x = 0.0
            while not stop.is_set():
                t0 = time.perf_counter()
                svc.tick()
                con.observe(svc)
                ticks.append(time.perf_counter() - t0)
                x += 0.1
                uav.report(x)
                time.sleep(0.05)

        loop = threading.Thread(target=mission_loop, daemon=True)
        loop.start()
        yield Rig(service, console, uav, stop, ticks, net.endpoint)
    finally:
        stop.set()
        if loop is not None:
            loop.join(5)
        if console is not None:
            console.close()
        if service is not None:
            service.close()
        net.close_all()
        mlog.close()
