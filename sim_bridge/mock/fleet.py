"""Many mock vehicles in one process: one loop, one thread, real time or faster.

The loop steps every vehicle at ``physics_rate_hz`` of simulated time and paces the steps
against the wall clock divided by ``speed``; between steps it sleeps, reading what every
socket received a quarter period before the step and again at it (``READ_AHEAD``; handled
at the fleet time of the last step, as on arrival), then steps. Simulated time is the step
count times the step, so a loaded machine slows the simulation down rather than making it
jump.

For tests, :meth:`MockFleet.start` runs the loop in a background thread::

    with MockFleet.start(count=2, base_port=free_port_block(2)) as fleet:
        host, port = fleet.address(0)          # where vehicle 0 listens
        fleet.wait_until(lambda f: f.truth(0).armed, timeout=5.0)
        fleet.link(1).configure(loss=0.2)      # 20 % loss both ways on vehicle 1
        fleet.truth(1).position_ned

The CLI runs the same loop in its main thread with :meth:`MockFleet.run`.
"""

from __future__ import annotations

import random
import selectors
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from types import TracebackType
from typing import Literal, Self, TypeVar

import numpy as np
import pymap3d

from sim_bridge.mock.endpoint import Address, Endpoint
from sim_bridge.mock.errors import FleetCrashed, FleetStateError
from sim_bridge.mock.faults import FaultCounters, LinkFaults
from sim_bridge.mock.geodesy import default_homes, ned_to_geodetic
from sim_bridge.mock.modes import Mode
from sim_bridge.mock.settings import Home, MockSettings
from sim_bridge.mock.signing import signing_timestamp
from sim_bridge.mock.vehicle import Event, LandedState, Vehicle, step_all

T = TypeVar("T")
MAX_LAG_PERIODS = 1
"""Periods behind schedule at which the loop stops stepping on and skips ahead: the physics
takes the missed steps at once, and the telemetry and the sensors go on from the step that
is due now. The vehicles' clocks (``time_boot_ms``) never fall behind the wall, as an
autopilot's do not: a companion maps them to its own clock once
(:mod:`companion.link.boot_clock`), and a boot clock that slowed whenever this machine was
busy would shift every pose it looks up by the lag (measured at 24 UAVs before: poses up to
0.35 s ahead of the exposures, 1.2 m at 5 m/s, and the target track ran away). Nor is a
message sent long after the instant it is stamped with, as a real autopilot's is not: the
loop used to run late steps one by one until it was 0.25 s behind, and at 48 UAVs (a mock
always a little behind, in a saw-tooth of 0 to 0.25 s) every message then arrived
tens of milliseconds after its stamp, the companions' boot clocks (the smallest offset over
5 s) put every fix that much late, and each detection's heading was that of 20-40 ms
before its exposure (8 mrad rms at 0.2 rad/s of yaw; ``benchmarks/residuals.py
--exposures``)."""
READ_AHEAD = 0.25
"""Periods before a step at which the loop reads its links the first time (it reads them again
at the step): the step then waits only for what came in the last quarter period."""
Direction = Literal["both", "inbound", "outbound"]


class FleetState(Enum):
    NEW = "new"
    RUNNING = "running"
    CLOSED = "closed"


@dataclass(frozen=True)
class VehicleTruth:
    """What vehicle ``index`` really does (no GPS error), at fleet time ``time``."""

    index: int
    sysid: int
    time: float
    position_ned: tuple[float, float, float]  # m, about its home
    velocity_ned: tuple[float, float, float]  # m/s
    yaw: float  # rad from north
    lat: float  # deg
    lon: float  # deg
    alt: float  # m (ellipsoidal)
    home: Home
    mode: Mode
    mode_name: str  # the autopilot's name, e.g. "OFFBOARD", "AUTO.LOITER", "GUIDED"
    armed: bool
    landed: bool
    landed_state: LandedState
    battery_remaining: float  # fraction
    setpoint_age: float  # s since the newest external setpoint


@dataclass(frozen=True)
class LinkCounters:
    """Per-link counters: what the faults did and what the vehicle dropped, by cause."""

    inbound: FaultCounters
    outbound: FaultCounters
    dropped: dict[str, int]
    received: dict[str, int]
    sent_datagrams: int


class LinkControl:
    """Fault controls of one vehicle's link, safe to call from any thread."""

    def __init__(self, fleet: MockFleet, endpoint: Endpoint) -> None:
        self._fleet = fleet
        self._endpoint = endpoint

    def _sides(self, direction: Direction) -> list[LinkFaults]:
        e = self._endpoint
        return {"both": [e.inbound, e.outbound], "inbound": [e.inbound], "outbound": [e.outbound]}[
            direction
        ]

    def configure(
        self,
        loss: float | None = None,
        delay_s: float | None = None,
        corrupt: float | None = None,
        direction: Direction = "both",
    ) -> None:
        """Set loss (probability), delay (s) and corruption (probability) of the link."""
        with self._fleet.lock:
            for side in self._sides(direction):
                side.configure(loss=loss, delay_s=delay_s, corrupt=corrupt)

    def cut(self, seconds: float, direction: Direction = "both") -> None:
        """Drop everything for ``seconds`` of fleet time from now."""
        with self._fleet.lock:
            for side in self._sides(direction):
                side.cut(self._fleet.time, seconds)

    def send_raw(self, data: bytes) -> None:
        """Send ``data`` to the vehicle's client as it is: malformed bytes on purpose."""
        with self._fleet.lock:
            self._endpoint.send_raw(data)

    def counters(self) -> LinkCounters:
        with self._fleet.lock:
            e = self._endpoint
            return LinkCounters(
                inbound=FaultCounters(**vars(e.inbound.counters)),
                outbound=FaultCounters(**vars(e.outbound.counters)),
                dropped={str(k): v for k, v in e.drops.items()},
                received=dict(e.received),
                sent_datagrams=e.sent_datagrams,
            )


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range for ``bind(port 0)`` (Linux), or the IANA one elsewhere."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as fh:
            low, high = (int(x) for x in fh.read().split())
        return low, high
    except (OSError, ValueError):
        return 49152, 65535


def free_port_block(count: int, host: str = "127.0.0.1", attempts: int = 200) -> int:
    """A base port P such that P .. P+count-1 are free UDP ports on ``host`` right now.

    The block is drawn below the kernel's ephemeral range, so that no socket bound to port
    0 afterwards (a vehicle's own, a client's) can take one of its ports before the client
    that wants it binds; each port is probed by binding it.
    """
    low, high = _ephemeral_range()
    candidates = (1024, low) if low - 1024 > count + 1 else (high + 1, 65536)
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(candidates[0], candidates[1] - count)
        socks: list[socket.socket] = []
        try:
            for port in range(base, base + count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((host, port))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return base
    raise OSError(f"no block of {count} free UDP ports found on {host}")


class MockFleet:
    """``count`` mock vehicles, vehicle ``i`` with system id ``first_sysid + i``.

    ``base_port``: vehicle ``i`` sends to ``host:(base_port + i)``; the default 0 sends
    nowhere until a client speaks (tests never use fixed ports; the CLI's default is 14540).
    ``homes``: one (lat, lon, alt) per vehicle, as :class:`Home` or tuples; by default
    ``home_spacing_m`` apart (see :func:`~sim_bridge.mock.geodesy.default_homes`).
    """

    def __init__(
        self,
        count: int = 1,
        settings: MockSettings | None = None,
        base_port: int = 0,
        homes: Sequence[Home | tuple[float, float, float]] | None = None,
        speed: float = 1.0,
        seed: int = 0,
        signing_clock: Callable[[], int] | None = None,
    ) -> None:
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        settings = settings or MockSettings()
        if settings.first_sysid + count - 1 > 255:
            raise ValueError(
                f"{count} vehicles from first_sysid {settings.first_sysid} exceed system id 255"
            )
        if not 0 <= base_port <= 65535 - count + 1:
            raise ValueError(f"base_port must leave room for {count} ports, got {base_port}")
        self.settings = settings
        self.speed = speed
        self.base_port = base_port
        self.homes = (
            [h if isinstance(h, Home) else Home(lat=h[0], lon=h[1], alt=h[2]) for h in homes]
            if homes is not None
            else default_homes(self.settings, count)
        )
        if len(self.homes) != count:
            raise ValueError(f"{len(self.homes)} homes for {count} vehicles")
        self.lock = threading.RLock()
        self.time = 0.0
        self.steps = 0
        self.overruns = 0
        # wall seconds each step started after its schedule, and how long it took
        self.tick_lateness: deque[float] = deque(maxlen=1 << 16)
        self.tick_duration: deque[float] = deque(maxlen=1 << 16)
        self.state = FleetState.NEW
        self._dt = 1.0 / self.settings.physics_rate_hz
        self._clock = signing_clock or (lambda: signing_timestamp(time.time()))
        self._homes = np.array([[h.lat, h.lon, h.alt] for h in self.homes])
        self._stop = threading.Event()
        # called after every physics step, under the lock (e.g. the simulated sensors)
        self.step_hooks: list[Callable[[], None]] = []
        self.step_unix = time.time()  # the wall time the last step's state is of (on time)
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        seeds = np.random.SeedSequence(seed).spawn(count)
        self.vehicles: list[Vehicle] = []
        self.endpoints: list[Endpoint] = []
        try:
            for i in range(count):
                vehicle_seed, inbound_seed = seeds[i].spawn(2)
                vehicle = Vehicle(
                    self.settings,
                    self.homes[i],
                    np.random.default_rng(vehicle_seed),
                    sysid=self.settings.first_sysid + i,
                )
                self.vehicles.append(vehicle)
                self.endpoints.append(
                    Endpoint(
                        vehicle,
                        self.settings,
                        i,
                        base_port,
                        np.random.default_rng(inbound_seed),
                        self._clock,
                    )
                )
        except BaseException:
            self._close_sockets()
            raise
        self._update_geodetic()

    # ------------------------------------------------------------ lifecycle

    @classmethod
    def start(
        cls,
        count: int = 1,
        settings: MockSettings | None = None,
        base_port: int = 0,
        homes: Sequence[Home | tuple[float, float, float]] | None = None,
        speed: float = 1.0,
        seed: int = 0,
        signing_clock: Callable[[], int] | None = None,
    ) -> MockFleet:
        """Build a fleet (arguments as :class:`MockFleet`) and run it in a background thread."""
        fleet = cls(count, settings, base_port, homes, speed, seed, signing_clock)
        try:
            fleet.start_thread()
        except BaseException:
            fleet.close()
            raise
        return fleet

    def start_thread(self) -> None:
        self._begin()
        self._thread = threading.Thread(target=self._run_guarded, name="mock-fleet", daemon=True)
        self._thread.start()

    def run(self, stop: threading.Event | None = None) -> None:
        """Run the loop in this thread until ``stop`` (or :meth:`close`) is set."""
        self._begin()
        if stop is not None:
            self._stop = stop
        self._loop()

    def _begin(self) -> None:
        if self.state is not FleetState.NEW:
            raise FleetStateError(f"the fleet is {self.state.value}; it runs once")
        self.state = FleetState.RUNNING

    def close(self) -> None:
        """Stop the loop, close every socket; raises FleetCrashed if the loop had died."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_sockets()
        self.state = FleetState.CLOSED
        if self._error is not None:
            error, self._error = self._error, None
            raise FleetCrashed(f"the mock fleet's loop died: {error!r}") from error

    def _close_sockets(self) -> None:
        for e in self.endpoints:
            e.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        """True while the loop runs (False after a crash or close)."""
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------ the loop

    def _run_guarded(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # kept for close(), which re-raises it
            self._error = exc

    def _loop(self) -> None:
        period = self._dt / self.speed
        selector = selectors.DefaultSelector()
        for e in self.endpoints:
            selector.register(e.sock, selectors.EVENT_READ, e)
        try:
            t0 = time.monotonic()
            k = 0
            while not self._stop.is_set():
                next_wall = t0 + (k + 1) * period
                # what the links received, read twice a step: a quarter period before it (most
                # of it), and at it (what came since); the vehicles act on it at the step
                # either way. Waking for each datagram as it came cost more than the reading
                # (739 wake-ups a second at 24 UAVs), and reading all of it at the step would
                # send the step's telemetry that much after the instant it is stamped with.
                for at in (next_wall - READ_AHEAD * period, next_wall):
                    wait = at - time.monotonic()
                    if wait > 0.0 and self._stop.wait(wait):
                        return
                    with self.lock:
                        for key, _ in selector.select(0.0):
                            endpoint: Endpoint = key.data
                            endpoint.on_readable(self.time)
                with self.lock:
                    now = time.monotonic()
                    if now >= next_wall:
                        late = now - next_wall
                        skip = int(late // period) if late >= MAX_LAG_PERIODS * period else 0
                        k += 1 + skip
                        next_wall += skip * period
                        # the state after this step is of next_wall, however late it runs:
                        # what is stamped with it (the simulated sensors' exposures) must be
                        # too, or a late step shifts every measurement by its lateness
                        self.step_unix = time.time() - (now - next_wall)
                        self._tick(1 + skip)
                        self.tick_lateness.append(late)
                        self.tick_duration.append(time.monotonic() - now)
                        if skip:
                            self.overruns += 1
        finally:
            selector.close()

    def _tick(self, steps: int = 1) -> None:
        """``steps`` physics steps (more than one: the loop skips ahead), then the
        telemetry and the step hooks of the last."""
        for _ in range(steps):
            step_all(self.vehicles, self._dt)
            self.steps += 1
        self.time = self.steps * self._dt
        self._update_geodetic()
        for e in self.endpoints:
            e.pump(self.time)
        # the vehicles' telemetry of a step leaves one after another (about 0.1 ms each): in
        # a fixed order the last of 48 would always send 5-6 ms after the instant it is
        # stamped with, which a companion's boot clock takes for its link's latency and so
        # puts every fix of that vehicle as late (a real autopilot sends its own as it has
        # it). Turned by one each step, each vehicle is first now and then, and the smallest
        # delay a boot clock sees over its window is the loopback's.
        n = len(self.endpoints)
        first = self.steps % n if n else 0
        for e in self.endpoints[first:] + self.endpoints[:first]:
            e.send_telemetry(self.time)
        for hook in self.step_hooks:
            hook()

    def _update_geodetic(self) -> None:
        estimated = np.array([v.estimated_position for v in self.vehicles])
        geo = ned_to_geodetic(estimated, self._homes)
        for e, row in zip(self.endpoints, geo, strict=True):
            e.geodetic = (float(row[0]), float(row[1]), float(row[2]))

    # ------------------------------------------------------------ the harness

    def __len__(self) -> int:
        return len(self.vehicles)

    def address(self, i: int) -> Address:
        """Where vehicle ``i`` listens (send to it here; it answers from here)."""
        return self.endpoints[i].address

    def client_address(self, i: int) -> Address | None:
        """Where vehicle ``i`` sends its telemetry now."""
        with self.lock:
            return self.endpoints[i].peer

    def sysid(self, i: int) -> int:
        return self.vehicles[i].sysid

    def link(self, i: int) -> LinkControl:
        return LinkControl(self, self.endpoints[i])

    def truth(self, i: int) -> VehicleTruth:
        with self.lock:
            v = self.vehicles[i]
            h = v.home
            lat, lon, alt = pymap3d.ned2geodetic(*v.position, h.lat, h.lon, h.alt)
            return VehicleTruth(
                index=i,
                sysid=v.sysid,
                time=v.time,
                position_ned=(float(v.position[0]), float(v.position[1]), float(v.position[2])),
                velocity_ned=(float(v.velocity[0]), float(v.velocity[1]), float(v.velocity[2])),
                yaw=v.yaw,
                lat=float(lat),
                lon=float(lon),
                alt=float(alt),
                home=h,
                mode=v.mode,
                mode_name=v.mode_name,
                armed=v.armed,
                landed=v.landed,
                landed_state=v.landed_state,
                battery_remaining=v.battery.remaining,
                setpoint_age=v.setpoint_age(),
            )

    def events(self, i: int) -> list[Event]:
        """Vehicle ``i``'s log: arming, mode changes (with the reason), landing, refusals."""
        with self.lock:
            return list(self.vehicles[i].events)

    def with_vehicle(self, i: int, fn: Callable[[Vehicle], T]) -> T:
        """Run ``fn`` on vehicle ``i`` under the fleet's lock (to read or poke its state)."""
        with self.lock:
            return fn(self.vehicles[i])

    def wait_until(
        self, predicate: Callable[[MockFleet], bool], timeout: float, poll: float = 0.01
    ) -> bool:
        """Poll ``predicate(fleet)`` until it holds or ``timeout`` wall seconds pass."""
        deadline = time.monotonic() + timeout
        while True:
            if self._error is not None:
                raise FleetCrashed(f"the mock fleet's loop died: {self._error!r}") from self._error
            if predicate(self):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(poll)
