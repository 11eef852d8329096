"""Fault drills: the whole mission on loopback with one fault of the field injected while
it tracks, and what came of it (``benchmarks/faults.py`` prints the matrix; the slow e2e
tests run a few rows).

Each :class:`Fault` says what it does, when, and what the architecture's failsafe table
says should happen (``expect``); :func:`run_drill` flies a mission on a
:class:`FaultStack` (the demo's processes, with a :class:`sim_bridge.netfault.LinkFault`
proxy in front of the router for the links a fault needs, a
:class:`sim_bridge.netfault.DatagramCut` relay on a UAV's MAVLink), injects the fault
``settle_s`` into the tracking phase, and measures, from the ground service and its log:

- the minimum separation over the whole flight (judged against the spec's d_sep, the
  companions' separation keeping's 2 m) and from
  the fault's start (what the fault did to it), and whether every UAV stayed inside the
  geofence;
- ``recovered_s``: from the end of the fault until every planned UAV is back in formation
  (supervision: lifecycle in_formation, offboard, slot error under its bound) and within
  1 m of its slot; None if not within ``recover_within_s``;
- the commands sent, and those neither acknowledged nor reported; the autopilot's
  refusals per UAV (its status counters);
- the mission's outcome, its failure reason, the departures from the formation and how
  soon after the fault's start the first was noticed (``reported_s``);
- whether the mission log is complete: no silence over ``LOG_GAP_S`` inside any ground
  service's log (the one that died and the one that resumed are two logs), the mission done
  at its end;
- which processes were alive at the end.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from gcs.demo import Child, DemoSettings, DemoStack
from gcs.demo_run import ground_settings, start_truth
from gcs.mission import Phase
from gcs.missionlog import LogKind, MissionLog, read_log
from gcs.resume import resume_point
from gcs.service import GroundService
from gcs.summary import MissionSummary, collect, summarize_flight
from protocol.keys import GCS, OPERATOR
from protocol.messages import Lifecycle, UavState, UavStatus
from protocol.receive import Received
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings
from sim_bridge.mock.fleet import free_port_block
from sim_bridge.netfault import DatagramCut, LinkFault

GEOFENCE_RADIUS_M = 300.0  # companion.settings.GeofenceSettings defaults
GEOFENCE_CEILING_M = 120.0
BACK_WITHIN_M = 1.0
LOG_GAP_S = 1.0  # the states alone come at 50 Hz per UAV: a longer silence is a hole
SKEWED = ("import time; _wall = time.time; time.time = lambda: _wall() + {offset!r}; "
          "import runpy; runpy.run_module('infoswarm.cli', run_name='__main__', alter_sys=True)")
"""``python -c`` that runs ``infoswarm`` with the wall clock off by ``offset`` seconds."""


@dataclass(frozen=True)
class Fault:
    name: str
    expect: str  # what the failsafe table says should happen
    duration_s: float = 5.0
    recovers: bool = True  # the formation should be back within 10 s of the fault's end
    proxied: tuple[str, ...] = ()  # "victim" (a follower UAV), "gcs": their Zenoh link;
    # "victim-mavlink": the victim's MAVLink link (a DatagramCut between mock and companion)
    mock_sets: tuple[str, ...] = ()
    clock_offset_s: float = 0.0  # the ground computer's clock off by this
    victim_clock_offset_s: float = 0.0  # the victim companion's computer's clock off by this
    restart_gcs: bool = False  # the ground service dies at the fault, a new one resumes
    ground_gone: bool = False  # the ground service dies at the fault for good: an observer
    # (sender operator, no liveliness token) logs the states and statuses from then on
    companion_overrides: tuple[str, ...] = ()  # KEY=VALUE of every companion's settings
    ground_overrides: tuple[str, ...] = ()  # KEY=VALUE of the ground settings
    max_refusals: int | None = None  # the autopilot's refusals a UAV may see (None: any)


@dataclass
class DrillResult:
    fault: Fault
    summary: MissionSummary | None = None
    victim: int | None = None
    recovered_s: float | None = None
    min_separation_m: float | None = None  # the whole flight (assembly included)
    fault_separation_m: float | None = None  # from the fault's start to the end
    d_sep_m: float = 2.0  # the companions' separation keeping's (the spec's d_sep)
    injected_at: float | None = None  # mission time
    reported_s: float | None = None  # from the fault to the first departure noticed
    inside_geofence: bool = True
    commands: int = 0
    unanswered: int = 0  # neither acknowledged nor reported
    alive: dict[str, bool] = field(default_factory=dict)
    refusals: dict[int, int] = field(default_factory=dict)  # uav -> the autopilot's refusals
    clock_offsets: dict[int, float] = field(default_factory=dict)  # uav -> as it measured
    drops: dict[int, int] = field(default_factory=dict)  # uav -> messages its rules dropped
    log_gap_s: float | None = None  # the longest silence inside one ground service's log
    log_ends_done: bool = False  # the last log ends with the mission done
    error: str | None = None
    wall_s: float = 0.0
    down: dict[int, bool] = field(default_factory=dict)  # ground gone: uav -> landed, disarmed

    @property
    def log_complete(self) -> bool:
        """The mission log has no hole (LOG_GAP_S) and ends with the mission done."""
        return self.log_ends_done and self.log_gap_s is not None and self.log_gap_s <= LOG_GAP_S

    @property
    def ok(self) -> bool:
        s = self.summary
        if self.error is not None or s is None:
            return False
        sep_ok = self.min_separation_m is not None and self.min_separation_m >= self.d_sep_m
        if self.fault.ground_gone:  # no mission to finish: every UAV down, none too close
            return (sep_ok and self.inside_geofence and bool(self.down)
                    and all(self.down.values()) and all(self.alive.values()))
        recovered = self.recovered_s is not None and self.recovered_s <= 10.0
        most = self.fault.max_refusals
        if most is not None and any(n > most for n in self.refusals.values()):
            return False
        return (sep_ok and self.inside_geofence and self.unanswered == 0 and self.log_complete
                and all(self.alive.values()) and (recovered or not self.fault.recovers)
                and s.outcome == "success")


class FaultStack(DemoStack):
    """The demo's processes, with fault proxies for the UAVs in ``proxied`` (by id)."""

    def __init__(self, settings: DemoSettings, out: Path, mock_sets: tuple[str, ...] = ()
                 ) -> None:
        super().__init__(settings, out)
        self.mock_sets = mock_sets
        self.proxies: dict[str, LinkFault] = {}
        self.via: dict[int, str] = {}
        self.mavlink_cuts: dict[int, DatagramCut] = {}  # uav -> the relay on its MAVLink
        self.clock_offsets: dict[int, float] = {}  # uav -> its computer's clock off by this

    def cut_mavlink_of(self, uav: int) -> DatagramCut:
        """Put a relay between the mock's vehicle ``uav`` and its companion (before the
        fleet starts): the mock sends to its usual port, the companion listens on another."""
        if uav not in self.mavlink_cuts:
            self.mavlink_cuts[uav] = DatagramCut.start(self.mav_base + uav, free_port_block(1))
        return self.mavlink_cuts[uav]

    @property
    def router_port(self) -> int:
        return int(self.router_endpoint.rsplit(":", 1)[1])

    def proxy(self, name: str) -> LinkFault:
        if name not in self.proxies:
            self.proxies[name] = LinkFault.start(("127.0.0.1", self.router_port))
        return self.proxies[name]

    def via_proxy(self, name: str) -> str:
        """The endpoint of proxy ``name``, in the router's scheme (TLS passes through the
        proxy's bytes; the router's certificate names 127.0.0.1, the address dialled)."""
        scheme = self.router_endpoint.split("/", 1)[0]
        return scheme + "/" + self.proxy(name).endpoint.split("/", 1)[1]

    def spawn(self, name: str, argv: list[str], nice: int | None = None) -> Child:
        """The demo's processes, the mock with the fault's settings (``mock_sets``)."""
        if name == "mock":
            argv = [*argv, *(a for kv in self.mock_sets for a in ("--set", kv))]
        return super().spawn(name, argv, nice)

    def companion_argv(self, i: int) -> list[str]:
        argv = super().companion_argv(i)
        if i in self.via:
            argv = [a.replace(self.router_endpoint, self.via[i]) for a in argv]
        if i in self.clock_offsets:  # its process's wall clock (time.time) off, as a
            # computer's whose clock disagrees; Zenoh's stamps are the router's (Rust's)
            assert argv[1:3] == ["-m", "infoswarm.cli"], argv
            argv = [argv[0], "-c", SKEWED.format(offset=self.clock_offsets[i]), *argv[3:]]
        if i in self.mavlink_cuts:
            mine = f"udpin:127.0.0.1:{self.mav_base + i}"
            relayed = f"udpin:127.0.0.1:{self.mavlink_cuts[i].to_port}"
            argv = [relayed if a == mine else a for a in argv]
        return argv

    def transport_via(self, endpoint: str, sender: str, clock: Callable[[], float]
                      ) -> Transport:
        config = self.fleet.zenoh_config(sender.replace("/", "-")) if self.fleet else None
        return Transport.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint,),
                                            config_file=config),
                              self.keys, sender, clock=clock)

    def __enter__(self) -> FaultStack:
        return self

    def stop_all(self, grace_s: float = 8.0) -> dict[str, int | None]:
        codes = super().stop_all(grace_s)
        for p in self.proxies.values():
            p.close()
        for r in self.mavlink_cuts.values():
            r.close()
        return codes


Inject = Callable[[FaultStack, int], Callable[[], None]]
"""Start the fault on the stack (the victim UAV's id); returns what ends it."""


def run_drill(fault: Fault, inject: Inject, out: Path, *, uavs: int = 4,
              track_s: float = 35.0, settle_s: float = 4.0, recover_within_s: float = 15.0,
              seed: int = 0, sensors: bool = False) -> DrillResult:
    """``sensors``: track on the swarm's own simulated detections (the demo's default) or,
    by default here, on the simulator's truth plus noise, so that a row measures its fault
    and not the perception (with 4 UAVs the detections lose the track about 4 s after the
    target starts to move, fault or not: benchmarks/faults.py, second run)."""
    out.mkdir(parents=True, exist_ok=True)
    result = DrillResult(fault)
    wall0 = time.monotonic()
    demo = DemoSettings(uavs=uavs, duration_s=track_s, mission="drill", seed=seed,
                        sensors=sensors,
                        companion_overrides=("failsafe.neighbour_stale_s=0.5",
                                             *fault.companion_overrides))
    victim = uavs - 1  # the highest id (its link is proxied before the fleet starts)
    mlog = MissionLog(out / "mission.jsonl")
    logs: list[Path] = []  # the logs of ground services that died
    with FaultStack(demo, out, fault.mock_sets) as stack:
        if "victim" in fault.proxied:
            stack.via[victim] = stack.via_proxy("victim")
        if "victim-mavlink" in fault.proxied:
            stack.cut_mavlink_of(victim)
        if fault.victim_clock_offset_s:
            stack.clock_offsets[victim] = fault.victim_clock_offset_s
        stack.start_fleet()
        settings = ground_settings(demo, stack, list(fault.ground_overrides))
        offset = fault.clock_offset_s
        ground_clock = (lambda: time.time() + offset) if offset else time.time
        gcs_endpoint = stack.via_proxy("gcs") if "gcs" in fault.proxied else (
            stack.router_endpoint)
        gcs_net = stack.transport_via(gcs_endpoint, GCS, ground_clock)
        sim_net = stack.sim_transport()
        service = GroundService(settings, gcs_net, mlog)
        truth = start_truth(demo, sim_net, service)
        try:
            service.start()
            loop = _Loop(service)
            loop.until(lambda: service.phase is Phase.TRACK, 200.0)
            result.victim = victim
            loop.run_for(settle_s)
            result.injected_at = service.clock()
            end = inject(stack, victim)
            if fault.restart_gcs:  # it dies (its liveliness goes), a new one takes over
                service.close()
                gcs_net.close()
                mlog.close()
                time.sleep(fault.duration_s)
                point = resume_point(read_log(mlog.path))
                logs.append(mlog.path)
                mlog = MissionLog(out / "mission-resumed.jsonl")
                gcs_net = stack.transport_via(gcs_endpoint, GCS, ground_clock)
                service = GroundService(settings, gcs_net, mlog)
                service.start()
                if point is None:
                    raise RuntimeError("the log of the ground service gives no resume point")
                service.resume_from(point)
                loop = _Loop(service)
            elif fault.ground_gone:
                service.close()
                gcs_net.close()
                mlog.close()
                logs.append(mlog.path)
                mlog = MissionLog(out / "mission-observed.jsonl")
                gcs_net = stack.transport_via(stack.router_endpoint, OPERATOR, time.time)
                result.down = _observe_until_down(gcs_net, mlog, uavs, timeout_s=300.0)
            else:
                loop.run_for(fault.duration_s)
            end()
            ended = time.monotonic()
            if not fault.ground_gone:
                if loop.until(lambda: _back(service), recover_within_s, fail=False):
                    result.recovered_s = time.monotonic() - ended
                loop.until(lambda: service.finished, 200.0, fail=False)
            result.alive = {n: c.alive() for n, c in stack.children.items()}
        except Exception as exc:  # a drill reports what broke, the matrix goes on
            result.error = f"{type(exc).__name__}: {exc}"
        finally:
            service.close()
            truth.close()
            gcs_net.close()
            sim_net.close()
            mlog.close()
    # judged as the demo's verdict judges it: the spec's d_sep (supervision.d_sep_m, 2 m),
    # not the flown plan's wider slot spacing (FLOWN_SLOT_SPACING_M, allocation.d_sep_m)
    result.d_sep_m = settings.supervision.d_sep_m
    _judge_log(result, [*logs, mlog.path], settings.phases.formation_tolerance_m)
    result.wall_s = time.monotonic() - wall0
    return result


def _observe_until_down(net: Transport, mlog: MissionLog, uavs: int, timeout_s: float
                        ) -> dict[int, bool]:
    """Log every UAV's states and statuses (as the ground's log has them) until all
    ``uavs`` are landed and disarmed, or ``timeout_s``: a swarm without its ground. Whether
    each is, as its last status said."""
    keys = net.keys
    down: dict[int, bool] = {}

    def status(r: Received[UavStatus]) -> None:
        mlog.write(r.received_at, LogKind.STATUS, r.body)
        down[r.body.uav_id] = not r.body.armed and r.body.lifecycle in (
            Lifecycle.LANDED, Lifecycle.READY)

    def state(r: Received[UavState]) -> None:
        mlog.write(r.received_at, LogKind.STATE, r.body)

    states = net.subscribe(keys.all_states, UavState, state)
    statuses = net.subscribe(keys.all_statuses, UavStatus, status)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline and not (
                len(down) >= uavs and all(down.values())):
            time.sleep(0.2)
        time.sleep(1.0)  # the last states of the landed
    finally:
        states.close()
        statuses.close()
    return dict(down)


class _Loop:
    def __init__(self, service: GroundService) -> None:
        self.service = service
        self.period = 1.0 / service.settings.loop_hz

    def until(self, cond: Callable[[], bool], timeout_s: float, fail: bool = True) -> bool:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                if fail:
                    raise TimeoutError(f"not within {timeout_s:.0f} s "
                                       f"(phase {self.service.phase.value})")
                return False
            self.service.tick()
            time.sleep(self.period)
        return True

    def run_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.until(lambda: time.monotonic() >= end or self.service.finished, seconds + 5.0,
                   fail=False)


def _back(service: GroundService) -> bool:
    """Every planned UAV back in formation (supervision) and within 1 m of its slot."""
    if service.supervisor.out or service.plan is None or service.estimate is None:
        return False
    views = service.fleet.views(service.clock(), service.plan, service.estimate.position)
    ids = [s.uav_id for s in service.plan.slots if s.uav_id is not None]
    errors = [views[u].slot_error_m if u in views else None for u in ids]
    return all(e is not None and e <= BACK_WITHIN_M for e in errors)


def _judge_log(result: DrillResult, paths: list[Path], tolerance_m: float) -> None:
    """The summary of the last log (the service that finished the mission); separation,
    geofence and commands over all of them."""
    per_log = [list(read_log(p)) for p in paths]
    records = [r for recs in per_log for r in recs]
    gaps = []
    for recs in per_log:
        ts = sorted(r.t for r in recs)
        gaps += [b - a for a, b in itertools.pairwise(ts)]
    result.log_gap_s = max(gaps, default=None)
    result.log_ends_done = any(r.kind is LogKind.EVENT and r.body.get("phase") == "done"
                               for r in per_log[-1])
    flight = collect(records)
    result.summary = summarize_flight(collect(read_log(paths[-1])), tolerance_m)
    result.min_separation_m = summarize_flight(flight, tolerance_m).min_separation_m
    if result.injected_at is not None:
        after = collect(r for r in records if r.t >= result.injected_at)
        result.fault_separation_m = summarize_flight(after, tolerance_m).min_separation_m
    for seq in flight.states.values():
        for _, p, _ in seq:
            if math.hypot(p[0], p[1]) > GEOFENCE_RADIUS_M or p[2] > GEOFENCE_CEILING_M:
                result.inside_geofence = False
    if result.injected_at is not None:
        told = [r.t for r in records if r.kind is LogKind.NOTICE and "left_formation" in r.body
                and r.t >= result.injected_at]
        result.reported_s = min(told) - result.injected_at if told else None
    for r in records:
        if r.kind is LogKind.STATUS:
            counters = r.body.get("counters", {})
            n = int(counters.get("autopilot_refusals", 0))
            uid = int(r.body["uav_id"])
            result.refusals[uid] = max(n, result.refusals.get(uid, 0))
            dropped = sum(int(v) for k, v in counters.items() if k.startswith("dropped"))
            result.drops[uid] = max(dropped, result.drops.get(uid, 0))
            if r.body.get("clock_offset_s") is not None:
                result.clock_offsets[uid] = float(r.body["clock_offset_s"])
    sent = {r.body["command_id"] for r in records
            if r.kind is LogKind.COMMAND and "sender" not in r.body}
    acked = {r.body["command_id"] for r in records if r.kind is LogKind.ACK}
    result.commands = len(sent)
    reported = sum(1 for r in records if r.kind is LogKind.NOTICE
                   and "not acknowledged" in str(r.body.get("reason", "")))
    result.unanswered = max(0, len(sent - acked) - reported)
