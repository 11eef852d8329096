"""The ground service: the mission's state machine wired to Zenoh.

One :class:`GroundService` per mission. The intake's thread (:mod:`gcs.intake`) feeds the
fleet registry with every UAV's states, Zenoh's threads the rest: the statuses, the tracker
and two queues (acknowledgements, the operator's commands); the mission loop
(:meth:`GroundService.tick`, at ``loop_hz``) publishes the target estimate, asks the state
machine what to do, does it, and reports commands that nobody acknowledged in time.
Every message seen or sent is written to the mission log.

Planning uses what is really there: the allocation is capped by the cameras and LiDARs
online, the prior is the tracker's predicted covariance, and the planned slots are given
to the UAVs by minimum total travel (:mod:`gcs.assignment`).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gcs.assignment import OnlineUav, assign_slots
from gcs.fleet import FleetRegistry
from gcs.intake import BurstIntake, Intake
from gcs.landing import clear_places, landing_plan
from gcs.live_view import LiveSnapshot
from gcs.mission import (
    Event,
    Intent,
    MakePlan,
    MissionMachine,
    OperatorWord,
    Phase,
    Relocate,
    Replan,
    SpreadToLand,
    UavView,
)
from gcs.missionlog import LogKind, MissionLog
from gcs.perception_summary import counts_between, late_share
from gcs.picture import SwarmPicturePublisher
from gcs.planning import PlanningResult, PlanSettings, plan_formation
from gcs.planning.planner import draw_plan
from gcs.resume import ResumePoint
from gcs.separation import SeparationWatch
from gcs.settings import GroundSettings
from gcs.supervision import OwnWays, Supervisor, notice_body, observed
from gcs.target_feed import TargetFeed, TargetSource, TrackStatus, estimate_message
from gcs.tracking import DetectionTracker, plan_steady_state
from infoswarm.columns import relocation_plan
from infoswarm.domain.detection import Detection
from infoswarm.domain.estimate import TrackEstimate
from infoswarm.domain.plan import Plan, Sensor
from infoswarm.errors import InfoswarmError
from protocol.channels import BoundedQueue
from protocol.detection_rules import DetectionLimits, detection_check
from protocol.keys import GCS, OPERATOR
from protocol.messages import (
    LAND_COLUMN_BLOCKED,
    RETURN_COLUMN_BLOCKED,
    Ack,
    AckResult,
    Command,
    CommandKind,
    PlanMessage,
    TargetEstimate,
    UavState,
    UavStatus,
    new_command_id,
)
from protocol.receive import Received
from protocol.transport import (
    AliveChange,
    AliveWatch,
    DrainedSubscription,
    Publisher,
    Qos,
    Subscription,
    Transport,
)

log = logging.getLogger(__name__)

STATE_RING = 8192
"""Every UAV's states Zenoh keeps between two drains of the intake (:mod:`gcs.intake`):
3.4 s of 48 UAVs' at 50 Hz, 1.6 s of 100 UAVs'."""

DETECTION_RING = 4096
"""Detections Zenoh keeps between two bursts' takes (:class:`gcs.intake.BurstIntake`): 3.5
s of 48 UAVs' (40 cameras at 30 Hz, 8 LiDARs at 10 Hz)."""

OPERATOR_WORDS = {
    CommandKind.HOLD: OperatorWord.HOLD,
    CommandKind.START_FORMATION: OperatorWord.RESUME,
    CommandKind.LAND: OperatorWord.LAND,
    CommandKind.RETURN: OperatorWord.RETURN,
    CommandKind.ABORT: OperatorWord.ABORT,
}


RESEND_S = 0.5  # a command is put again (same id) this often until every UAV answered
FUSION_LOG_S = 1.0  # the fusion's counts logged this often (the summary takes a phase's from them)
LATE_SPAN_S = 10.0  # the live view's share of late detections is over about this long


@dataclass
class PendingCommand:
    command: Command
    publisher: Publisher[Command]
    sent_at: float
    waiting_for: set[int]
    last_put: float
    refused: dict[int, str] = field(default_factory=dict)
    reported: bool = False


class GroundService:
    """The mission, on an open transport. Call :meth:`start`, then :meth:`tick` in a loop."""

    def __init__(
        self,
        settings: GroundSettings,
        transport: Transport,
        mission_log: MissionLog,
        clock: Callable[[], float] | None = None,
    ) -> None:
        if transport.sender != GCS:
            raise InfoswarmError("the ground service's transport must be opened as 'gcs'")
        self.settings = settings
        self.transport = transport
        self.log = mission_log
        self.clock = clock or transport.clock  # mission time (protocol.clocks)
        self.fleet = FleetRegistry(settings.status_timeout_s)
        self.target = TargetFeed(settings.target, settings.tracker, settings.fusion,
                                 DetectionTracker(settings.fusion, settings.plan.sensors.camera))
        self.track_status = TrackStatus.NONE
        self._waiting_for_target: tuple[tuple[int, ...], float] | None = None  # ids, since
        self.truth: TargetEstimate | None = None  # the simulator's, for the live error
        self.machine = MissionMachine(settings.phases, started=self.clock())
        self.plan: Plan | None = None
        self.planning: tuple[PlanSettings, PlanningResult] | None = None  # the first planning
        self.estimate: TrackEstimate | None = None
        self.last_estimate: TrackEstimate | None = None  # the newest there was (a landing's anchor)
        self.pending: list[PendingCommand] = []
        self._acks: BoundedQueue[Received[Ack]] = BoundedQueue(1024)
        self._operator: BoundedQueue[Received[Command]] = BoundedQueue(64)
        self._operator_seen: set[str] = set()
        self._events_logged = 0
        self._notices_logged = 0
        self.notices: list[Event] = []  # the machine's and the service's, in order
        self._last_target_pub = -math.inf
        self._fusion_logged = -math.inf
        self._fusion_seen: deque[dict[str, int]] = deque(  # the last counts logged
            maxlen=round(LATE_SPAN_S / FUSION_LOG_S) + 1)
        self._closers: list[Callable[[], None]] = []
        self._streams: dict[str, Subscription[Any] | DrainedSubscription[Any]] = {}  # intake()
        self.phase_listeners: list[Callable[[Phase], None]] = []
        self.supervisor = Supervisor(settings.supervision)  # who left the formation
        self.own_ways = OwnWays()  # what a companion decided on its own, told
        sup = settings.supervision
        self.separation = SeparationWatch(sup.d_sep_m, sup.separation_clear_m,
                                          sup.separation_state_age_s)  # who came too close
        self._resume: tuple[ResumePoint, float] | None = None  # a mission to take over

    # ---- wiring ------------------------------------------------------------------------

    def start(self) -> None:
        t, keys = self.transport, self.transport.keys
        self._target_pub = t.publisher(keys.target, TargetEstimate, Qos.CONTROL)
        self._cmd_all = t.publisher(keys.command_all, Command, Qos.CONTROL)
        self._cmd_pubs: dict[int, Publisher[Command]] = {}
        self.plan_server = t.serve_plan()
        self.picture = SwarmPicturePublisher(t, self.settings.swarm_hz)
        self.detection_rules = t.rules(Detection, "gcs detections", check=detection_check(
            DetectionLimits.from_sensors(self.settings.plan.sensors.camera,
                                         self.settings.plan.sensors.lidar)))
        states = t.subscribe_drained(keys.all_states, UavState, capacity=STATE_RING)
        detections = t.subscribe_drained(keys.all_detections, Detection,
                                         capacity=DETECTION_RING, rules=self.detection_rules)
        self._streams = {
            "states": states,
            "statuses": t.subscribe(keys.all_statuses, UavStatus, self._on_status),
            "acks": t.subscribe(keys.all_acks, Ack, self._on_ack),
            "commands": t.subscribe(keys.command_all, Command, self._on_command),
            "detections": detections,
            "truth": t.subscribe(keys.sim_truth, TargetEstimate, self._on_truth),
            "track": t.subscribe(keys.track, TargetEstimate, self._on_track),
        }
        subs: list[Subscription[Any] | DrainedSubscription[Any] | AliveWatch] = [
            *self._streams.values(), t.watch_alive(keys.all_alive_uavs, self._on_alive)]
        t.declare_alive(keys.alive_gcs)
        self._intake = Intake(states, self._on_states, 1.0 / self.settings.intake_hz)
        self._intake.start()
        self._detections = BurstIntake(detections, self._on_detections,
                                       self.settings.detection_gather_s, "ground detections")
        self._detections.start()
        # closed in reverse: the intakes first (the states' takes a last round before its
        # subscription is undeclared; the detections' undeclares its own, ending its wait)
        self._closers += [s.close for s in subs] + [self.plan_server.close, self.picture.close,
                                                    self._intake.close, self._detections.close]

    def intake(self) -> dict[str, dict[str, Any]]:
        """What the ground took in so far, per stream: ``accepted``, ``missed`` (sent and
        never accepted: lost on the way or refused, :attr:`ReceiveRules.missed`) and
        ``dropped`` per cause (non-zero only)."""
        return {name: {"accepted": sub.rules.accepted, "missed": sub.rules.missed,
                       "dropped": {c.value: n for c, n in sub.rules.dropped.items() if n}}
                for name, sub in self._streams.items()}

    def close(self) -> None:
        for close in reversed(self._closers):
            try:
                close()
            except InfoswarmError:
                log.debug("closing a declaration failed", exc_info=True)
        self._closers.clear()

    def _on_states(self, msgs: list[Received[UavState]]) -> None:
        for msg in msgs:
            self.fleet.on_state(msg.body, msg.received_at)
            self.picture.note(msg.body)
            self.log.write(msg.received_at, LogKind.STATE, msg.body)

    def _on_status(self, msg: Received[UavStatus]) -> None:
        self.fleet.on_status(msg.body, msg.received_at)
        self.log.write(msg.received_at, LogKind.STATUS, msg.body)

    def _on_ack(self, msg: Received[Ack]) -> None:
        self._acks.put(msg)
        self.log.write(msg.received_at, LogKind.ACK, msg.body)

    def _on_command(self, msg: Received[Command]) -> None:
        if msg.header.sender == OPERATOR:
            self._operator.put(msg)
            self.log.write(msg.received_at, LogKind.COMMAND,
                           {**msg.body.model_dump(mode="json"), "sender": OPERATOR})

    def _on_detections(self, msgs: list[Received[Detection]]) -> None:
        for msg, fused in zip(msgs, self.target.on_detections(
                [(m.body, m.received_at) for m in msgs]), strict=True):
            if fused:
                self.log.write(msg.received_at, LogKind.DETECTION, msg.body)

    def _on_truth(self, msg: Received[TargetEstimate]) -> None:
        self.target.on_truth(msg.body)
        self.truth = msg.body
        self.log.write(msg.received_at, LogKind.TRUTH, msg.body)

    def _on_track(self, msg: Received[TargetEstimate]) -> None:
        self.target.on_track(msg.body)

    def _on_alive(self, change: AliveChange) -> None:
        if change.where is not None and change.where.uav_id is not None:
            self.fleet.on_alive(change.where.uav_id, change.alive, self.clock())

    # ---- the loop ----------------------------------------------------------------------

    @property
    def phase(self) -> Phase:
        return self.machine.phase

    @property
    def finished(self) -> bool:
        return self.machine.phase in (Phase.DONE, Phase.FAILED)

    def operator(self, word: OperatorWord) -> None:
        """The operator's word given to this process (e.g. Ctrl-C in the live view)."""
        self._run(self.machine.operator(self.clock(), word))

    def tick(self) -> None:
        now = self.clock()
        self.target.advance(now)
        est = self.target.estimate(now)
        self._follow_track(now, self.target.status(now))
        self.estimate = est
        if est is not None:
            self.last_estimate = est
        if est is not None and now - self._last_target_pub >= 1.0 / self.settings.target.publish_hz:
            self._publish_target(now, est)
        self.picture.publish_due(now)
        if now - self._fusion_logged >= FUSION_LOG_S:
            self.log_fusion(now)
        for op in self._operator.drain():
            word = OPERATOR_WORDS.get(op.body.kind)
            if word is None or op.body.command_id in self._operator_seen:
                continue  # the operator re-sends a command until answered: act on it once
            self._operator_seen.add(op.body.command_id)
            self.machine.operator(now, word)  # the operator's command already went out
        self._collect_acks(now)
        if not self._take_over(now):
            return
        if self._waiting_for_target is not None:
            self._make_plan(self._waiting_for_target[0])
        self._maybe_replan(now, est)
        views = self.fleet.views(now, self.plan, None if est is None else est.position)
        self._run(self.machine.step(now, views))
        self._flush_events()
        self._supervise(now, views)

    def log_fusion(self, now: float) -> None:
        """The fusion's counts so far into the log (the summary takes the track phase's
        from them: how many detections came too late to be fused), with its reorder window;
        nothing unless the estimate is the swarm's own detections fused."""
        self._fusion_logged = now
        if self.target.source is TargetSource.DETECTIONS:
            counts = asdict(self.target.counters())
            self._fusion_seen.append(counts)
            self.log.write(now, LogKind.FUSION, {
                **counts, "reorder_window_s": self.settings.fusion.reorder_window_s})

    def late_share(self) -> float | None:
        """Of the detections of about the last ``LATE_SPAN_S`` seconds, the share the
        fusion dropped as late (None: none, or no counts yet)."""
        if len(self._fusion_seen) < 2:
            return None
        return late_share(counts_between(self._fusion_seen[0], self._fusion_seen[-1]))

    def _publish_target(self, now: float, est: TrackEstimate) -> None:
        msg = estimate_message(est)
        self._target_pub.put(msg)
        self.log.write(now, LogKind.TARGET, msg)
        self.log.write(now, LogKind.TRACK, {
            "stamp": est.stamp, "position": est.position.tolist(),
            "velocity": est.velocity.tolist(),
            "position_covariance": est.covariance[:3, :3].tolist(),
            "status": self.track_status.value,
        })
        self._last_target_pub = now

    def _follow_track(self, now: float, status: TrackStatus) -> None:
        """The track's changes are notices: started, lost (the companions then hold)."""
        if status is self.track_status:
            return
        was, self.track_status = self.track_status, status
        self.log.write(now, LogKind.TRACK, {"stamp": now, "status": status.value})
        if status is TrackStatus.TRACKING:
            again = "re" if was is TrackStatus.LOST else ""
            self._notice(Event(now, self.phase, f"target track {again}started from the "
                               "swarm's detections"))
        elif status is TrackStatus.LOST:
            self._notice(Event(now, self.phase, "target track lost: no accepted detection for "
                               f"{self.settings.fusion.lost_after_s:.1f} s"))

    def _run(self, intents: list[Intent]) -> None:
        for intent in intents:
            if isinstance(intent, MakePlan):
                self._make_plan(intent.uav_ids)
            elif isinstance(intent, Replan):
                self._replan(intent)
            elif isinstance(intent, SpreadToLand):
                self._spread_to_land()
            elif isinstance(intent, Relocate):
                self._relocate(intent.uav_ids)
            else:
                self.send(intent.kind, intent.uav_id, intent.altitude_m)
        self._flush_events()

    def _flush_events(self) -> None:
        for ev in self.machine.events[self._events_logged:]:
            self.log.write(ev.t, LogKind.EVENT, {"phase": ev.phase.value, "reason": ev.reason})
            log.info("phase %s: %s", ev.phase.value, ev.reason)
            for listener in self.phase_listeners:
                listener(ev.phase)
        self._events_logged = len(self.machine.events)
        for ev in self.machine.notices[self._notices_logged:]:
            self._notice(ev)
        self._notices_logged = len(self.machine.notices)

    def _notice(self, ev: Event, extra: dict[str, object] | None = None) -> None:
        self.notices.append(ev)
        self.log.write(ev.t, LogKind.NOTICE,
                       {"phase": ev.phase.value, "reason": ev.reason, **(extra or {})})
        log.warning("%s", ev.reason)

    def _supervise(self, now: float, views: Mapping[int, UavView]) -> None:
        records = self.fleet.snapshot()
        seen = observed(views, records, now)
        for dep in self.supervisor.observe(now, self.phase, self.machine.uav_ids, seen):
            text = dep.text if dep.back_at is None else f"UAV {dep.uav_id} back in formation"
            self._notice(Event(now, self.phase, text), notice_body(dep))
        for text in self.own_ways.observe(records):
            self._notice(Event(now, self.phase, text))
        states = [r.state for r in records.values() if r.state is not None]
        armed = {r.uav_id for r in records.values() if r.status is not None and r.status.armed}
        for breach in self.separation.observe(now, states, armed):
            self._notice(Event(now, self.phase, breach.text), {"separation": {
                "uavs": list(breach.pair), "distance_m": breach.distance_m,
                "closest_m": breach.closest_m, "ended": breach.ended}})

    def resume_from(self, point: ResumePoint) -> None:
        """Take over the mission of a ground service that died (gcs.resume): serve its plan
        again now (the same plan_id, nothing re-planned) and, once its UAVs are heard (or
        after ``status_timeout_s + 2`` s), carry on in its phase (:meth:`_take_over`)."""
        now = self.clock()
        self._publish_plan(point.plan.plan)
        self._resume = (point, now)

    def _take_over(self, now: float) -> bool:
        """Whether the mission machine runs this tick (False: still waiting to resume)."""
        if self._resume is None:
            return True
        point, asked = self._resume
        heard = {u.uav_id for u in self.fleet.online(now)}
        if not set(point.uav_ids) <= heard and now - asked < self.settings.status_timeout_s + 2:
            return False  # a UAV not heard yet would look lost and be planned out
        self._resume = None
        self._run(self.machine.resume(now, point.phase, point.uav_ids, point.elapsed_s,
                                      point.converged))
        return True

    # ---- planning ----------------------------------------------------------------------

    def _make_plan(self, uav_ids: tuple[int, ...]) -> None:
        """Plan, or wait (``target_wait_s``) for a target estimate when there is none yet:
        with no cue the swarm's sensors on the ground may be the first to see it."""
        now = self.clock()
        if self.target.estimate(now) is None:
            if self._waiting_for_target is None:
                self._waiting_for_target = (uav_ids, now)
                self._notice(Event(now, self.phase, "waiting for a target estimate to plan "
                                   "about (no cue given, no track yet)"))
            elif now - self._waiting_for_target[1] >= self.settings.target_wait_s:
                self._waiting_for_target = None
                self._run(self.machine.plan_failed(
                    now, f"no target estimate within {self.settings.target_wait_s:.0f} s: "
                    "no cue ([gcs.target.cue]) and the swarm's sensors have not seen it"))
            return
        self._waiting_for_target = None
        planned = self._plan_and_publish(uav_ids, now)
        done = self.clock()  # planning takes seconds at 48 UAVs: the next phase starts now
        if isinstance(planned, str):
            self._run(self.machine.plan_failed(done, planned))
        else:
            self._run(self.machine.plan_ready(done, planned))

    def _replan(self, intent: Replan) -> None:
        """The fleet in flight changed: plan for the UAVs left (Alg. 1 capped by their
        sensors, then Alg. 2), assign by minimum travel from where they are, publish."""
        planned = self._plan_and_publish(intent.uav_ids, self.clock())
        done = self.clock()
        if isinstance(planned, str):
            self._run(self.machine.replan_failed(done, planned))
        else:
            self._run(self.machine.replan_ready(done, planned, intent.reason))

    def _plan_and_publish(self, uav_ids: tuple[int, ...], now: float) -> tuple[int, ...] | str:
        """Plan for those of ``uav_ids`` online and publish: the UAVs given a slot, or why
        there is no plan."""
        online = [u for u in self.fleet.online(now) if u.uav_id in uav_ids]
        est = self.target.estimate(now)
        if est is None:
            return "no target estimate yet"
        try:
            plan = self._plan_for(online, est, now)
        except InfoswarmError as exc:
            return str(exc)
        self._publish_plan(plan)
        return tuple(s.uav_id for s in plan.slots if s.uav_id is not None)

    def _plan_for(self, online: list[OnlineUav], est: TrackEstimate, now: float) -> Plan:
        s = self.settings.plan
        cams = sum(1 for u in online if u.sensor is Sensor.CAMERA)
        lidars = sum(1 for u in online if u.sensor is Sensor.LIDAR)
        if cams + lidars == 0:
            raise InfoswarmError("no UAV online to plan for")
        target = tuple(float(x) for x in est.position)
        ahead = self.target.estimate(now + self.settings.prior_horizon_s) or est
        capped = s.model_copy(update={
            "target_enu_m": target,
            "sensors": s.sensors.model_copy(update={
                "camera": s.sensors.camera.model_copy(update={"fleet_max": cams}),
                "lidar": s.sensors.lidar.model_copy(update={"fleet_max": lidars}),
            }),
            "allocation": s.allocation.model_copy(
                update={"n_max": max(2, min(s.allocation.n_max, cams + lidars))}
            ),
            "prior": s.prior.model_copy(update={"sigma_m": max(0.05, ahead.position_sigma_m)}),
        })
        replan = self.planning is not None and self.settings.fly_draw is None
        if replan:  # in flight the report's 100 hemispherical baselines (half the planning
            # time: 1.2 s of a re-plan on the loaded machine) are not planned again
            formation = capped.formation.model_copy(update={"hemispherical_draws": 1})
            result = plan_formation(capped.model_copy(update={"formation": formation}),
                                    created_unix=now)
        else:
            result = plan_formation(capped, created_unix=now)
            self.planning = (capped, result)  # the mission's first plan: the plan report's
        chosen = result.plan if self.settings.fly_draw is None else draw_plan(
            result, self.settings.fly_draw, created_unix=now)
        assignment = assign_slots(chosen, online, est.position)
        if assignment.unassigned:
            self._notice(Event(now, self.phase, f"UAVs {list(assignment.unassigned)} have no "
                               "slot in the plan and stay on the ground"))
        return self._with_prediction(assignment.plan)

    def _with_prediction(self, plan: Plan) -> Plan:
        """The plan with the steady-state sigma its formation predicts for the tracker."""
        g = self.settings
        sigma = plan_steady_state(plan, schedule=g.sensing, sensor_settings=g.plan.sensors,
                                  accel_psd=g.fusion.accel_psd,
                                  position_sigma_m=g.uav_position_sigma_m).sigma_m
        figures = plan.figures.model_copy(update={"predicted_sigma_m": sigma})
        return plan.model_copy(update={"figures": figures})

    def _spread_to_land(self) -> None:
        """Publish the landing formation (gcs.landing) when the formation needs one."""
        now = self.clock()
        last = self.last_estimate  # the target may be lost: the landing does not need it
        anchor = None if last is None else (
            float(last.position[0]), float(last.position[1]), float(last.position[2]))
        spread = None if self.plan is None else landing_plan(
            self.plan, self.settings.phases.landing, anchor or self.plan.target)
        if spread is not None:
            self._publish_plan(spread)
        self._run(self.machine.spread_ready(now, spread is not None))

    def _relocate(self, uav_ids: tuple[int, ...]) -> None:
        """Publish clear columns for the held UAVs (gcs.landing.clear_places) as an
        anchored plan, clear of every other UAV heard (landed or not, of the mission or
        not)."""
        now = self.clock()
        clearance = self.settings.phases.landing.clearance_m
        states = {u: rec.state for u, rec in self.fleet.snapshot().items()
                  if rec.state is not None}
        held = {u: states[u].position for u in uav_ids if u in states}
        if self.plan is None or len(held) < len(uav_ids):
            unknown = sorted(set(uav_ids) - set(held))
            why = "no plan" if self.plan is None else f"no position of UAVs {unknown}"
            self._run(self.machine.relocate_ready(now, False, why))
            return
        places = clear_places(
            held, [s.position for u, s in states.items() if u not in held], clearance)
        if places is None:
            why = f"no column {clearance:g} m clear of the others near them"
            self._run(self.machine.relocate_ready(now, False, why))
            return
        try:
            plan = relocation_plan(self.plan, places)
        except ValueError as exc:  # a held UAV of no slot: its sensor is not known
            self._run(self.machine.relocate_ready(now, False, str(exc)))
            return
        self._publish_plan(plan)
        in_place = tuple(u for u, q in places.items()  # clear where it is: ring point 0
                         if (q[0], q[1]) == (held[u][0], held[u][1]))
        self._run(self.machine.relocate_ready(now, True, in_place=in_place))

    def _publish_plan(self, plan: Plan) -> None:
        self.plan = plan
        msg = PlanMessage(plan=plan, origin=self.settings.origin)
        self.plan_server.set(msg)
        # logged when published: planning takes seconds at 48 UAVs (its plan says when it
        # was made). It may take longer than the companions' target_fresh_s (1.3 s measured
        # on a loaded machine): a fresh estimate goes out before the commands that follow,
        # which a companion refuses on a stale one (issue 12, the fault matrix's re-plans)
        after = self.clock()
        self.log.write(after, LogKind.PLAN, msg)
        fresh = self.target.estimate(after)
        if fresh is not None:
            self._publish_target(after, fresh)

    def _maybe_replan(self, now: float, est: TrackEstimate | None) -> None:
        limit = self.settings.replan_distance_m
        if limit is None or est is None or self.plan is None:
            return
        if self.phase not in (Phase.FORMATION, Phase.TRACK):
            return
        drift = float(np.linalg.norm(est.position - np.asarray(self.plan.target)))
        if drift < limit:
            return
        ids = {s.uav_id for s in self.plan.slots}
        online = [u for u in self.fleet.online(now) if u.uav_id in ids]
        try:
            plan = self._plan_for(online, est, now)
        except InfoswarmError as exc:
            self._notice(Event(now, self.phase, f"re-planning failed: {exc}"))
            return
        self._notice(Event(now, self.phase, f"target {drift:.1f} m from the plan's: re-planned"))
        self._publish_plan(plan)
        self.send(CommandKind.START_FORMATION, None)

    # ---- commands ----------------------------------------------------------------------

    def send(self, kind: CommandKind, uav_id: int | None, altitude_m: float | None = None
             ) -> Command:
        now = self.clock()
        plan_id = self.plan.plan_id if kind is CommandKind.START_FORMATION and self.plan else None
        cmd = Command(command_id=new_command_id(), kind=kind, uav_id=uav_id,
                      altitude_m=altitude_m, plan_id=plan_id)
        if uav_id is None:
            pub = self._cmd_all
            waiting = set(self.machine.uav_ids) or {
                u.uav_id for u in self.fleet.online(now)
            }
        else:
            pub = self._cmd_pubs.get(uav_id) or self.transport.publisher(
                self.transport.keys.command(uav_id), Command
            )
            self._cmd_pubs[uav_id] = pub
            waiting = {uav_id}
        pub.put(cmd)
        self.pending.append(PendingCommand(cmd, pub, now, waiting, last_put=now))
        self.log.write(now, LogKind.COMMAND, cmd)
        return cmd

    def _collect_acks(self, now: float) -> None:
        by_id = {p.command.command_id: p for p in self.pending}
        for msg in self._acks.drain():
            if msg.body.reason.startswith((LAND_COLUMN_BLOCKED, RETURN_COLUMN_BLOCKED)):
                # the operator's land or return too
                self.machine.held_by_companion(msg.body.uav_id)
            p = by_id.get(msg.body.command_id)
            if p is None:
                continue
            p.waiting_for.discard(msg.body.uav_id)
            if msg.body.result is not AckResult.ACCEPTED:
                p.refused[msg.body.uav_id] = msg.body.reason
                b = msg.body
                self._notice(Event(now, self.phase, f"UAV {b.uav_id} {b.result.value} "
                                   f"'{p.command.kind.value}': {b.reason}"))
                if b.result is AckResult.FAILED and p.command.kind is CommandKind.START_FORMATION:
                    self.machine.no_rejoin.add(b.uav_id)  # its autopilot said no, for good
        keep = []
        for p in self.pending:
            late = now - p.sent_at > self.settings.ack_timeout_s
            if p.waiting_for and late and not p.reported:
                p.reported = True
                self._notice(Event(now, self.phase, f"'{p.command.kind.value}' not acknowledged "
                                   f"by UAVs {sorted(p.waiting_for)} within "
                                   f"{self.settings.ack_timeout_s:.1f} s"))
            if p.waiting_for and not late:
                if now - p.last_put >= RESEND_S:
                    p.publisher.put(p.command)  # same id: the companion answers it once
                    p.last_put = now
                keep.append(p)
        self.pending = keep

    # ---- what the operator sees --------------------------------------------------------

    def snapshot(self) -> LiveSnapshot:
        now = self.clock()
        uavs = self.fleet.snapshot()
        return LiveSnapshot(
            now=now,
            started=self.machine.started,
            phase=self.phase,
            plan=self.plan,
            target=None if self.estimate is None else self.estimate.position,
            uavs=uavs,
            online={u: self.fleet.is_online(r, now) for u, r in uavs.items()},
            notices=tuple(self.notices),
            comms=self.settings.plan.comms,
            left=self.supervisor.out,
            track_status=self.track_status.value,
            track_sigma_m=None if self.estimate is None else
            float(math.sqrt(np.trace(self.estimate.covariance[:3, :3]))),
            truth_error_m=self._truth_error(now),
            late_share=self.late_share(),
        )

    def _truth_error(self, now: float) -> float | None:
        """|estimate - truth| at ``now`` (the truth extrapolated from its stamp), simulation."""
        if self.truth is None or self.estimate is None:
            return None
        truth = np.asarray(self.truth.position) + np.asarray(self.truth.velocity) * (
            now - self.truth.stamp)
        est = self.estimate.position + self.estimate.velocity * (now - self.estimate.stamp)
        return float(np.linalg.norm(est - truth))
