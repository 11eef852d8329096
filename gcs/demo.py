"""The whole mission on one machine: router, mock vehicles, companions, ground service.

:class:`DemoStack` starts each part as its own process (the ground service may run in
this one), with its output in ``<out>/logs/``; ``infoswarm demo`` and the end-to-end tests
use it. Everything is on loopback with ports chosen free at start.

Layout: the mission origin is the mock vehicles' first home (PX4 SITL's default); vehicle
``i``'s home lies ``5 i`` m east of it (``sim_bridge.mock`` settings), so every companion
must use the shared frame. The target starts ``target_start`` (ENU, m) from the origin,
holds still until the formation phase begins, then moves as in the paper's scenario.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from pydantic import BaseModel, ConfigDict, Field

from gcs.demo_hosts import companion_groups, die_with_parent, mock_layout_args, yield_to_ground
from infoswarm.domain.plan import Sensor
from infoswarm.procstat import cpu_seconds
from infoswarm.scheduling import group_nice
from protocol.keys import SIM, MissionKeys
from protocol.security import DemoFleet
from protocol.testing import free_port
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings
from sim_bridge.mock.fleet import free_port_block


class DemoSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    uavs: int = Field(default=6, ge=1, le=64, description="mock vehicles and companions")
    lidars: int | None = Field(
        default=None, ge=0, description="how many carry a LiDAR (None: one in six, at least 1; "
        "the planner, capped by the fleet, picks how many of each to fly)"
    )
    duration_s: float = Field(default=60.0, gt=0.0, le=3600.0, description="tracking time")
    mission: str = Field(default="demo", description="mission name (key prefix swarm/<name>)")
    target_start: tuple[float, float, float] = Field(
        default=(12.5, 24.0, 8.0),
        description="target's start, ENU m from the origin: about 20 m from the line of homes",
    )
    target_ramp_s: float = Field(
        default=5.0, ge=0.0, le=60.0, description="the released target speeds up from rest "
        "over this long (at most 0.18 m/s^2; 0: the scenario's 0.58 m/s at once, a step that "
        "made the first second's error 3x the steady state's)",
    )
    cue_offset_m: tuple[float, float, float] = Field(
        default=(1.5, -1.0, 0.0),
        description="the operator's designation of the target is off its truth by this much "
        "(ENU m): the estimate the swarm is planned and flown on until its sensors start a "
        "track (with sensors on)",
    )
    seed: int = Field(default=0, ge=0)
    timeout_s: float = Field(default=600.0, gt=0.0, description="give up after this long")
    companion_overrides: tuple[str, ...] = Field(
        default=(), description="extra --set KEY=VALUE for every companion"
    )
    routers: int = Field(
        default=1, ge=1, le=4, description="Zenoh routers, linked in a chain; the companion "
        "processes are spread over them (what a fleet split over machines would do)"
    )
    companions_per_process: int | None = Field(
        default=None, ge=1, le=64, description="companions per process (None: by size, "
        "one each up to 6 UAVs, else hosts of 12; gcs/demo_hosts.py)"
    )
    sensors: bool = Field(
        default=True,
        description="the mock vehicles carry simulated sensors (vehicle i: sensor_of(i)) and "
        "send their detections to their companions' local detector ports (docs/perception.md)",
    )
    world_priority: int | None = Field(
        default=None, ge=-20, le=19, description="the mock vehicles' nice value, and their "
        "scheduling group's (None: the demo's own): the simulated aircraft run first and keep "
        "their clock, and what is late is the software under test (`infoswarm mock "
        "--world-priority`; refused without the privilege, and said so in logs/mock.log). Off "
        "by default: at 48 UAVs on 2 cores, -10 (in effect once the group's nice was set too) "
        "starved the companions and no run of four converged, against two of two without; at "
        "24 the same either way (docs/mock.md)",
    )
    companion_nice: int | None = Field(
        default=10, ge=0, le=19, description="the companion processes' nice value, and their "
        "scheduling groups' (None: the demo's own): on one machine the ground service, which "
        "every UAV's target estimate comes from, and the simulated aircraft run before the "
        "companions, as on a field each has its own computer. Raising a nice value needs no "
        "privilege. Chosen, measured at 48 UAVs on 2 cores (docs/tracking.md): at the demo's "
        "own, 22.7-68.8 % of the detections came too late to fuse and no run of three "
        "succeeded; at 5, 0.2-15.5 % and four of eight; at 10, 0.0-0.7 %, four of four, and "
        "the loops less late (36-43 % of intervals against 49-68 % at 5); at 6 and 24 UAVs "
        "the same either way. On a slower hour at 10: 0.1-7.7 % and two of eleven "
        "(docs/scale.md): 48 UAVs are at this machine's edge whatever the value",
    )
    secure: bool = Field(
        default=True, description="mutual TLS, the fleet's ACL on the router and MAVLink "
        "signing, with a throwaway fleet in <out>/fleet (False: everything open; "
        "`infoswarm demo --insecure`)",
    )

    exposure_log: bool = Field(
        default=False, description="the mock writes each exposure's true pose to "
        "<out>/exposures.csv (a diagnostic: `benchmarks/residuals.py --exposures`)",
    )

    def sensor_of(self, i: int) -> Sensor:
        n_lidar = self.lidars if self.lidars is not None else max(1, self.uavs // 6)
        return Sensor.LIDAR if i < n_lidar else Sensor.CAMERA


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]

    def alive(self) -> bool:
        return self.proc.poll() is None


def _signal(child: Child, sig: int) -> None:
    """Signal the child's process group (it and anything it started), if it still runs."""
    if child.alive():
        with contextlib.suppress(ProcessLookupError):
            os.killpg(child.proc.pid, sig)


def infoswarm_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "infoswarm.cli", *args]


@dataclass
class DemoStack:
    settings: DemoSettings
    out: Path
    router_endpoint: str = field(init=False)
    mav_base: int = field(init=False)
    children: dict[str, Child] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        scheme = "tls" if self.settings.secure else "tcp"
        self.router_endpoints = [f"{scheme}/127.0.0.1:{free_port()}"
                                 for _ in range(self.settings.routers)]
        self.router_endpoint = self.router_endpoints[0]  # the ground service's
        # UDP blocks below the kernel's ephemeral range: the mock's 48 vehicle sockets bind
        # port 0, and one drawn inside a block chosen there took a companion's port (48 UAVs)
        self.mav_base = free_port_block(self.settings.uavs)
        # companion i's detector port; a block apart from the MAVLink ports (both are only
        # free when chosen, nothing binds them yet: at 48 UAVs two blocks drawn alone overlap)
        n = self.settings.uavs
        self.detection_base = free_port_block(n)
        while abs(self.detection_base - self.mav_base) < n:
            self.detection_base = free_port_block(n)
        self.keys = MissionKeys(self.settings.mission)
        # secured, a host gives each of its companions its own identity and MAVLink key
        self.companion_groups = companion_groups(
            self.settings.uavs, self.settings.companions_per_process,
            min_groups=self.settings.routers)
        self.fleet = DemoFleet.make(self.out / "fleet", range(self.settings.uavs),
                                    self.router_endpoints) if self.settings.secure else None
        """The throwaway fleet (None: insecure); its args() give each process its keys."""

    # ---- processes ---------------------------------------------------------------------

    def spawn(self, name: str, argv: list[str], nice: int | None = None) -> Child:
        """Start a child in a session of its own (at ``nice``, it and its scheduling group,
        if given), its output to ``logs/<name>.log``."""
        old = self.children.get(name)
        if old is not None:
            if old.alive():
                raise RuntimeError(f"{name} is still running")
            old.log.close()
        log = (self.out / "logs" / f"{name}.log").open("ab")
        env = dict(os.environ, PYTHONUNBUFFERED="1")

        def setup() -> None:  # in the child, after it made its session, before it runs
            die_with_parent()
            if nice is not None:
                yield_to_ground(nice)

        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=setup)
        child = Child(name, proc, log)
        self.children[name] = child
        return child

    def companion_priority(self) -> str:
        """What the companion processes run at, read back from them, in words ("" at the
        demo's own)."""
        if self.settings.companion_nice is None:
            return ""
        pids = [c.proc.pid for n, c in self.children.items()
                if n.startswith("companion") and c.alive()]
        if not pids:
            return ""
        nices = sorted({os.getpriority(os.PRIO_PROCESS, p) for p in pids})
        groups = sorted({g for p in pids if (g := group_nice(p)) is not None})
        said = "at nice " + "/".join(map(str, nices))
        if groups:
            said += ", their scheduling groups at " + "/".join(map(str, groups))
        return f"{said}: the ground service runs first"

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system) each running child has used so far (Linux /proc)."""
        out: dict[str, float] = {}
        for name, child in self.children.items():
            try:
                out[name] = cpu_seconds(child.proc.pid)
            except OSError:
                continue
        return out

    def client_settings(self, identity: str = "gcs") -> ZenohSettings:
        """A client's settings; ``identity`` (gcs, operator, sim, uav-<id>) picks its keys."""
        return ZenohSettings(
            mode=ZenohMode.CLIENT, connect=(self.router_endpoint,),
            config_file=self.fleet.zenoh_config(identity) if self.fleet else None,
        )

    def zenoh_args(self, identity: str) -> list[str]:
        """``--set`` arguments that give an infoswarm command ``identity``'s Zenoh keys."""
        return self.fleet.zenoh_args(identity) if self.fleet else []

    def operator_args(self) -> list[str]:
        """What ``infoswarm status|hold|land|abort`` needs to speak as the operator here."""
        ops = ["--connect", self.router_endpoint]
        if self.fleet:
            ops += ["--zenoh-config", str(self.fleet.zenoh_config("operator"))]
        return ops

    def start_router(self) -> None:
        self.spawn("router", infoswarm_cmd(
            "router", "--listen", self.router_endpoint,
            *(self.fleet.router_args() if self.fleet else ()),
        ))
        self._wait_router()
        for k, endpoint in enumerate(self.router_endpoints[1:], 1):  # each linked to the last
            self.spawn(f"router-{k}", infoswarm_cmd(
                "router", "--listen", endpoint, "--connect", self.router_endpoints[k - 1],
                *(self.fleet.router_args(k) if self.fleet else ())))
            self._wait_router(endpoint=endpoint, name=f"router-{k}")

    def router_of(self, uav: int) -> str:
        """The router the companion of ``uav`` connects to (its group's, round robin)."""
        for k, ids in enumerate(self.companion_groups):
            if uav in ids:
                return self.router_endpoints[k % len(self.router_endpoints)]
        return self.router_endpoint

    def _wait_router(self, timeout: float = 20.0, endpoint: str | None = None,
                     name: str = "router") -> None:
        endpoint = endpoint or self.router_endpoint
        host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                with socket.create_connection((host, int(port)), timeout=0.5):
                    return
            except OSError:
                if not self.children[name].alive():
                    raise RuntimeError(f"the Zenoh router exited; see logs/{name}.log") from None
                time.sleep(0.05)
        raise RuntimeError(f"the Zenoh router did not listen on {endpoint}")

    def start_mock(self) -> None:
        s = self.settings
        self.spawn("mock", infoswarm_cmd(
            "mock", "--count", str(s.uavs), "--base-port", str(self.mav_base),
            "--seed", str(s.seed), *self.sensor_args(), *mock_layout_args(s.uavs),
            *(self.fleet.mock_args() if self.fleet else ()),
            *(() if s.world_priority is None else ("--world-priority", str(s.world_priority))),
        ))

    def sensor_args(self) -> list[str]:
        """The mock's simulated sensors: vehicle i's detections to companion i's port."""
        s = self.settings
        if not s.sensors:
            return []
        return ["--sensors", ",".join(s.sensor_of(i).value for i in range(s.uavs)),
                "--detection-base-port", str(self.detection_base),
                "--zenoh-connect", self.router_endpoint, "--mission", s.mission,
                *(["--exposure-log", str(self.out / "exposures.csv")] if s.exposure_log else [])]

    def companion_argv(self, i: int) -> list[str]:
        s = self.settings
        return infoswarm_cmd(
            "--log-level", "INFO",
            "companion", "--uav-id", str(i), "--sensor", s.sensor_of(i).value,
            "--mavlink", f"udpin:127.0.0.1:{self.mav_base + i}",
            *(["--detection-port", str(self.detection_base + i)] if s.sensors else []),
            *self._companion_sets(self.router_of(i), i),
        )

    def host_argv(self, ids: list[int]) -> list[str]:
        s = self.settings
        uavs = [a for i in ids for a in (
            "--uav", f"{i}:{s.sensor_of(i).value}:udpin:127.0.0.1:{self.mav_base + i}"
            + (f"@{self.detection_base + i}" if s.sensors else ""))]
        return infoswarm_cmd("--log-level", "INFO", "companions", *uavs,
                             *(self.fleet.host_args() if self.fleet else ()),
                             *self._companion_sets(self.router_of(ids[0])))

    def _companion_sets(self, router: str, uav: int | None = None) -> list[str]:
        """The settings every companion gets; ``uav``'s own keys when it runs alone."""
        s = self.settings
        return [
            "--set", f"mission={s.mission}",
            "--set", "zenoh.mode=client",
            "--set", f'zenoh.connect=["{router}"]',
            *(self.fleet.companion_args(uav) if self.fleet and uav is not None else ()),
            *(a for o in s.companion_overrides for a in ("--set", o)),
        ]

    def start_companion(self, i: int) -> Child:
        return self.spawn(f"companion-{i}", self.companion_argv(i),
                          nice=self.settings.companion_nice)

    def start_fleet(self) -> None:
        self.start_router()
        self.start_mock()
        for ids in self.companion_groups:
            if len(ids) == 1:
                self.start_companion(ids[0])
            else:
                self.spawn(f"companions-{ids[0]}-{ids[-1]}", self.host_argv(ids),
                           nice=self.settings.companion_nice)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        child = self.children[name]
        _signal(child, sig)
        child.proc.wait(timeout=10)

    def open_transport(self, sender: str | None) -> Transport:
        """A session speaking as ``sender`` (None: a listener, with the operator's rights)."""
        identity = "operator" if sender is None else sender.replace("/", "-")
        return Transport.open(self.client_settings(identity), self.keys, sender)

    def sim_transport(self) -> Transport:
        return self.open_transport(SIM)

    def stop_all(self, grace_s: float = 8.0) -> dict[str, int | None]:
        """SIGTERM the companions (they hold and close their links) and wait for them, then
        the others (mock vehicles, a ground service), then the router; SIGKILL whatever
        outlives ``grace_s``."""
        companions = [n for n in self.children if n.startswith("companion")]
        router = [n for n in self.children if n == "router" or n.startswith("router-")]
        others = [n for n in self.children if n not in companions and n not in router]
        codes: dict[str, int | None] = {}
        for group in (companions, others, router):
            for name in group:
                child = self.children[name]
                _signal(child, signal.SIGTERM)
            deadline = time.monotonic() + grace_s
            for name in group:
                child = self.children[name]
                try:
                    child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    _signal(child, signal.SIGKILL)
                    child.proc.wait(timeout=5)
                codes[name] = child.proc.returncode
                child.log.close()
        return codes

    def __enter__(self) -> DemoStack:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()
