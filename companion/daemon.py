"""The companion daemon: one UAV's control loop between Zenoh and its autopilot.

Each tick (:meth:`Companion.step`), on a new position from the autopilot or at the latest
1.5 control periods after the last tick (:mod:`companion.loop`, which reads the link):

1. take in the newest plan and target estimate, the neighbours' states that arrived, and
   the results of finished commands;
2. follow the autopilot link (lost: stop and report; back: the operator's rule) and the
   vehicle (armed, landed, the mode: a mode nobody here asked for means a pilot took over,
   and the companion stops commanding at once and never asks again on its own);
3. answer the mission commands that arrived, each with an acknowledgement;
4. run the failsafe monitors (target estimate, ground service, neighbours);
5. in ``in_formation``, compute the setpoint (the controller, or braking, or keeping
   station) and send it through the guard; the offboard (GUIDED) switch is asked for only
   after ``offboard_prestream_s`` of streaming, as PX4 requires;
6. publish the UAV's state (on every new fix).

Then, once every companion due in the loop's round has ticked (:meth:`Companion.report`; an
aircraft's daemon runs it right after its one tick): publish the detections of the fixes
taken in (:mod:`companion.sensing`) and the status (``status_hz``, and on every lifecycle
transition). Neither feeds a setpoint or a state, so in a fleet host they wait for the
round's ticks instead of delaying the later companions' (docs/companion.md, "A fleet
host's loop").

Mode changes are declarative: the daemon keeps the mode it wants the autopilot in
(``_want``) and a worker thread asks for it (:mod:`companion.commands`) while the loop keeps
streaming, so a slow COMMAND_ACK never stops the setpoints.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Callable, Mapping

from pydantic import ValidationError

from companion.commands import CommandWorker, Job, JobDone, JobKind
from companion.control import ControlParams, SlotGeometry
from companion.control.late import LateReaction
from companion.failsafe import (
    Failsafe,
    GroundVerdict,
    GroundWatch,
    LinkVerdict,
    LinkWatch,
    TargetVerdict,
    TargetWatch,
    pilot_took_over,
)
from companion.frames import GeodeticOrigin, enu_to_ned, yaw_enu_to_ned
from companion.guard import guard_setpoint
from companion.inputs import (
    OwnState,
    own_state,
    slot_geometry,
    station_velocity,
)
from companion.landing import LandingColumn
from companion.lifecycle import AIRBORNE, ON_GROUND, Lifecycle, Phase, Transition
from companion.link.base import FlightMode, Telemetry, VehicleLink
from companion.link.signing import signing_counters
from companion.loop import run_companions
from companion.modekeeping import OffboardAttempts
from companion.refusals import CommandContext, refusal
from companion.sensing.publisher import DetectionPublisher
from companion.setpoint import formation_step
from companion.settings import CompanionSettings, LinkRegainedAction
from companion.status import status_counters, uav_status, worst_failsafe
from companion.vehicle import airborne, expected_modes, takeoff_reached
from companion.wire import MissionWire
from infoswarm.domain.plan import Plan
from protocol.messages import (
    Ack,
    AckResult,
    Command,
    CommandKind,
    TargetEstimate,
    UavState,
)
from protocol.messages import GeodeticOrigin as WireOrigin

log = logging.getLogger(__name__)

Vec3 = tuple[float, float, float]
_STOP_MODES = frozenset({FlightMode.HOLD, FlightMode.LAND, FlightMode.RETURN})
_PHASE_OF_MODE = {
    FlightMode.HOLD: Phase.HOLDING,
    FlightMode.LAND: Phase.LANDING,
    FlightMode.RETURN: Phase.LANDING,
}
MODE_RETRY_S = 1.0  # a refused or unanswered mode request is asked again after this
ACKS_KEPT = 128  # answered command ids remembered (a repeated command gets the same ack)
LATENCY_WINDOW = 500  # 10 s at 50 Hz


class Companion:
    """One UAV's daemon. ``step`` is one tick; ``run`` loops until ``stop`` is set."""

    def __init__(
        self,
        settings: CompanionSettings,
        link: VehicleLink,
        wire: MissionWire,
        *,
        wall: Callable[[], float] | None = None,
        mono: Callable[[], float] = time.monotonic,
        detections: DetectionPublisher | None = None,
    ) -> None:
        self.settings = settings
        self.link = link
        self.wire = wire
        self.detections = detections  # the sensor seam (companion.sensing), if a detector
        self._wall = wall or wire.clock  # mission time (protocol.clocks) unless a test's
        self._mono = mono
        fs = settings.failsafe
        o = settings.origin
        self.origin = GeodeticOrigin(o.lat_deg, o.lon_deg, o.alt_m)
        self.params = ControlParams.from_settings(settings.control)
        self._late = LateReaction(self.params)  # a late loop's wider separation zone
        self.period = 1.0 / settings.control.rate_hz
        self.lifecycle = Lifecycle(mono())
        self.lifecycle.on_transition(self._on_transition)
        self.worker = CommandWorker(link, settings.mavlink.flavour, mono)
        self.counters: Counter[str] = Counter()
        # position received -> setpoint sent, the last LATENCY_WINDOW setpoints (status: p50/p99)
        self.latency_s: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._target_watch = TargetWatch(fs)
        self._ground_watch = GroundWatch(fs)
        self._link_watch = LinkWatch(fs)
        self._link = LinkVerdict.NEVER
        self._active: set[Failsafe] = set()
        self._plan: Plan | None = None
        self._plan_version = 0
        self._geometry: SlotGeometry | None = None
        self._target: TargetEstimate | None = None
        self._neighbours: Mapping[int, UavState] = {}
        self._mode = FlightMode.UNKNOWN  # the autopilot's, as of this tick
        self._want: FlightMode | None = None
        self._want_reason = ""
        self._want_acks: list[str] = []
        self._want_asked_at: float | None = None
        # when the companion last asked the autopilot to arm, take off or change its mode
        # (submitted or answered): a heartbeat older than that says nothing new
        self._asked_at: float | None = None
        self._mode_changed_at: float | None = None  # our last accepted mode change
        self._stream_since: float | None = None
        self._setpoint_at: float | None = None  # our last setpoint sent (in formation)
        self._stall: tuple[float, float] | None = None  # (ended at, s) of the last long stall
        self._offboard_engaged = False
        self._offboard_tries = self._new_offboard_tries()  # companion.modekeeping
        self._station: Vec3 | None = None
        self._column = LandingColumn(settings.uav_id, fs, self.params.a_brake)
        self._takeoff_alt_m: float | None = None
        self._interrupted: Phase | None = None  # the phase a link loss interrupted
        self._acked: OrderedDict[str, Ack] = OrderedDict()
        self._status_due = 0.0
        self._ticked: tuple[Telemetry | None, OwnState | None] = (None, None)  # tel, own
        self._last_fix_at = -1.0
        self._published_fix = -1.0

    # ---- the loop -----------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Tick until ``stop`` (:mod:`companion.loop`: on every new position, at the latest
        1.5 periods after the last tick), then hand an airborne vehicle to its hold and
        close. The link must be connected with ``receive_thread=False``: the loop reads."""
        run_companions([self], stop, self._mono)

    def tick(self) -> None:
        """One tick whose failure is logged and counted, never the end of the daemon: a tick
        that fails sends no setpoint, and the autopilot's own offboard timeout holds."""
        self._guarded(self.step)

    def report(self) -> None:
        """After a tick, what it does not need first: the detections and the status
        (:meth:`publish_reports`), its failure logged and counted as a tick's."""
        self._guarded(self.publish_reports)

    def _guarded(self, step: Callable[[], None]) -> None:
        try:
            step()
        except Exception:
            self.counters["loop_errors"] += 1
            if self.counters["loop_errors"] <= 3:
                log.exception("control tick failed (the first 3 are logged, all counted)")

    def begin_stop(self) -> None:
        """The companion is stopping: an airborne vehicle in formation is handed to its hold
        (the loop keeps ticking, streaming, until it is: :attr:`stopped`)."""
        if self.lifecycle.phase is Phase.IN_FORMATION and self._link is LinkVerdict.UP:
            self._request(FlightMode.HOLD, "companion stopping")

    @property
    def stopped(self) -> bool:
        """No longer streaming to a vehicle in formation (after :meth:`begin_stop`)."""
        return self.lifecycle.phase is not Phase.IN_FORMATION or self._link is not LinkVerdict.UP

    def close(self) -> None:
        """Close the command worker, the detector's seam, the wire and the link."""
        self.worker.close()
        if self.detections is not None:
            self.detections.close()
        self.wire.close()
        self.link.close()

    def step(self) -> None:
        now, wall = self._mono(), self._wall()
        tel = self.link.telemetry()
        self._mode = tel.mode
        self._take_inputs()
        for done in self.worker.finished():
            self._job_done(done)
        self._follow_link(now, tel)
        if self._link is LinkVerdict.UP:
            self._follow_vehicle(now, tel)
        own = own_state(tel, self.origin)
        if own is not None and self.lifecycle.phase in ON_GROUND:
            self._column.on_ground(own.position)
        for received in self.wire.commands.drain():
            self._answer(received.body, now, wall, own)
        self._watch_failsafes(now, wall, own)
        self._ask_for_mode(now)
        if own is not None:
            self._stream(now, wall, own)
            self._publish_state(now, wall, own)
        self._ticked = (tel, own)

    def publish_reports(self) -> None:
        """The detections measured up to now, each with the pose of the fixes about its
        exposure (the link's newest telemetry: a fix read since the tick is in it), and the
        status when due."""
        now, wall = self._mono(), self._wall()
        tel = self.link.telemetry()
        if self.detections is not None:
            ticked, own = self._ticked
            if tel is not ticked:  # a newer snapshot: positions came since the tick
                own = own_state(tel, self.origin)
            self.detections.on_tick(wall, now, tel, own, self.origin)
        if now >= self._status_due:
            self._publish_status(now, tel)

    # ---- inputs -------------------------------------------------------------------------

    def _take_inputs(self) -> None:
        version = self.wire.plan.version
        if version != self._plan_version:
            self._plan_version = version
            received = self.wire.plan.get()
            if received is not None:
                self._adopt_plan(received.body.plan, received.body.origin)
        target = self.wire.target.get()
        self._target = target.body if target is not None else None
        self._neighbours = self.wire.neighbour_states()

    def _adopt_plan(self, plan: Plan, origin: WireOrigin | None) -> None:
        if origin is not None:
            new = GeodeticOrigin(origin.lat_deg, origin.lon_deg, origin.alt_m)
            if new != self.origin:
                log.warning("mission origin set by the plan: %s (was %s)", new, self.origin)
                self.origin = new
                self._column.launch = None  # in the frame of the origin before
                if self.lifecycle.phase is Phase.IN_FORMATION:  # every position just jumped
                    self._request(FlightMode.HOLD, "mission origin changed in flight")
        self._plan = plan
        self._column.drop()  # the ground's plan, not the UAV's own way to a column or home
        self.wire.follow_plan(plan)
        self._geometry = slot_geometry(plan, self.settings.uav_id)
        log.info("plan %s adopted: slot %s", plan.plan_id,
                 None if self._geometry is None else self._geometry.slot)
        if self._geometry is None and self.lifecycle.phase is Phase.IN_FORMATION:
            self._request(FlightMode.HOLD, f"plan {plan.plan_id} has no slot for this UAV")

    # ---- lifecycle helpers --------------------------------------------------------------

    def _to(self, phase: Phase, reason: str) -> bool:
        """Enter ``phase`` if the table allows it from here; False (and nothing) if not."""
        life = self.lifecycle
        if life.phase is phase:
            return False
        if not life.can(phase):
            log.debug("lifecycle: %s -> %s not taken (%s)", life.phase, phase, reason)
            return False
        life.to(phase, self._mono(), reason)
        return True

    def _on_transition(self, change: Transition) -> None:
        self._status_due = 0.0  # publish the new phase on this tick
        if change.previous is Phase.IN_FORMATION:
            self._stream_since = None
            self._setpoint_at = None  # a stream started later has no gap to this one
            self._offboard_engaged = False
            self._station = None
            if self._want is FlightMode.OFFBOARD:
                self._clear_want("formation left")

    def _request(self, mode: FlightMode, reason: str, command_id: str | None = None) -> None:
        """Want the autopilot in ``mode`` (asked by the worker, retried until it is)."""
        if self._want is not mode:
            self._clear_want(f"superseded by {mode}")
            self._want, self._want_reason, self._want_asked_at = mode, reason, None
            log.info("want %s: %s", mode, reason)
        if command_id is not None:
            self._want_acks.append(command_id)

    def _clear_want(self, why: str, result: AckResult = AckResult.FAILED) -> None:
        for command_id in self._want_acks:
            self._ack(command_id, result, "" if result is AckResult.ACCEPTED else why)
        self._want, self._want_acks = None, []

    def _start_formation(self, now: float, reason: str, command_id: str | None) -> None:
        self._to(Phase.IN_FORMATION, reason)
        self._stream_since = now
        self._offboard_engaged = False
        self._offboard_tries = self._new_offboard_tries()
        self._request(FlightMode.OFFBOARD, reason, command_id)

    def _new_offboard_tries(self) -> OffboardAttempts:
        return OffboardAttempts(self.settings.mavlink.offboard_prestream_s,
                                self.settings.mode_keeping)

    # ---- commands to the autopilot ------------------------------------------------------

    def _ask_for_mode(self, now: float) -> None:
        want = self._want
        if want is not None and self._pilot_has_it():
            self._clear_want("a pilot has the vehicle")  # never fight: ask for nothing
            return
        if want is None or self._link is not LinkVerdict.UP or self.worker.busy:
            return
        if want is FlightMode.OFFBOARD:
            if not self._offboard_tries.may_ask(now, self._stream_since):
                return  # streaming for the lead, or backing off after a refusal
        elif self._want_asked_at is not None and now - self._want_asked_at < MODE_RETRY_S:
            return
        self._want_asked_at = self._asked_at = now
        self.worker.submit(Job(JobKind.MODE, mode=want))

    def _job_done(self, done: JobDone) -> None:
        job, result = done.job, done.result
        self._asked_at = done.finished_at
        if result.ok and job.kind in (JobKind.MODE, JobKind.TAKEOFF):
            self._mode_changed_at = done.finished_at
        if not result.ok:
            self.counters["autopilot_refusals"] += 1
            log.warning("autopilot: %s %s (%s)", result.command, result.outcome, result.detail)
        if job.kind is JobKind.MODE:
            self._mode_done(job, result.ok, f"{result.outcome}: {result.detail}")
            return
        if job.kind is JobKind.TAKEOFF and result.ok:
            self._takeoff_alt_m = job.altitude_m
            self._to(Phase.TAKING_OFF, f"takeoff to {job.altitude_m} m accepted")
        if job.command_id is not None:
            ok = AckResult.ACCEPTED if result.ok else AckResult.FAILED
            self._ack(job.command_id, ok, "" if result.ok else f"autopilot: {result.detail}")

    def _mode_done(self, job: Job, ok: bool, detail: str) -> None:
        mode = job.mode
        if mode is None or mode is not self._want or self._pilot_has_it():
            return  # superseded, or no longer ours to ask
        if not ok:
            if mode is FlightMode.OFFBOARD:  # keep streaming; retry with a longer lead
                given_up = self._offboard_tries.refused(self._mono(), detail)
                if given_up is not None:
                    log.error("%s; not asking again, holding", given_up)
                    self.counters["offboard_given_up"] += 1
                    self._clear_want(given_up)
                    self._request(FlightMode.HOLD, given_up)
            return  # a stop mode is asked again after MODE_RETRY_S
        if mode is FlightMode.OFFBOARD:
            self._offboard_engaged = True
            self._clear_want("", AckResult.ACCEPTED)
            return
        self._clear_want("", AckResult.ACCEPTED)
        self._to(_PHASE_OF_MODE[mode], f"{mode} accepted ({self._want_reason})")

    # ---- following the link and the vehicle ---------------------------------------------

    def _pilot_has_it(self) -> bool:
        return Failsafe.PILOT_OVERRIDE in self._active

    def _follow_link(self, now: float, tel: Telemetry) -> None:
        verdict = self._link_watch.verdict(now, tel.heard_at)
        was, self._link = self._link, verdict
        if verdict is LinkVerdict.LOST and was is LinkVerdict.UP:
            self.counters["link_losses"] += 1
            self._active.add(Failsafe.LINK_LOST)
            phase = self.lifecycle.phase
            self._interrupted = phase
            self._clear_want("autopilot link lost")
            if phase in AIRBORNE or phase is Phase.FAILSAFE:
                self._to(Phase.FAILSAFE, "autopilot link lost")
            else:
                self._to(Phase.WAITING_FOR_LINK, "autopilot link lost")
        elif verdict is LinkVerdict.UP and was is LinkVerdict.LOST:
            self._active.discard(Failsafe.LINK_LOST)
            if self.lifecycle.phase is Phase.FAILSAFE and not self._pilot_has_it():
                self._link_regained(now, tel)

    def _link_regained(self, now: float, tel: Telemetry) -> None:
        action = self.settings.failsafe.link_regained_action
        if not tel.armed:
            return  # _follow_vehicle takes it to landed / ready
        log.warning("autopilot link back; rule: %s", action)
        if action is LinkRegainedAction.RESUME and self._interrupted is Phase.IN_FORMATION:
            self._start_formation(now, "link back: resuming the formation", None)
        elif action is LinkRegainedAction.LAND:
            self._stop_checked(FlightMode.LAND, "link back: landing (operator's rule)",
                               self._wall(), own_state(tel, self.origin))
        else:
            self._request(FlightMode.HOLD, "link back: holding (operator's rule)")

    def _follow_vehicle(self, now: float, tel: Telemetry) -> None:
        phase = self.lifecycle.phase
        flying = airborne(tel)
        if phase is Phase.WAITING_FOR_LINK:
            if not tel.armed:
                self._to(Phase.READY, "autopilot heard, disarmed")
            elif not flying:
                self._to(Phase.ARMED, "autopilot heard, armed on the ground")
            elif tel.mode is FlightMode.HOLD:
                self._to(Phase.HOLDING, "autopilot heard, holding in the air")
            else:
                self._took_over(f"found flying in {tel.mode}")
            return
        asked = self._asked_at
        if tel.heartbeat_at is None or (asked is not None and tel.heartbeat_at < asked):
            return  # the heartbeat predates our last request: its armed and mode are no news
        if not tel.armed:
            if phase in (Phase.ARMED, Phase.LANDED) or (phase in AIRBORNE and not flying):
                self._to(Phase.LANDED if phase in AIRBORNE else Phase.READY, "disarmed")
                self._to(Phase.READY, "disarmed")
            elif phase is Phase.FAILSAFE and not flying:
                self._active.discard(Failsafe.PILOT_OVERRIDE)  # a flight ends a takeover
                self._to(Phase.LANDED, "disarmed on the ground")
                self._to(Phase.READY, "disarmed")
            return
        if phase is Phase.READY:
            self._to(Phase.ARMED, "armed")
        elif phase is Phase.LANDING and not flying:
            self._to(Phase.LANDED, "on the ground")
        elif phase is Phase.TAKING_OFF and takeoff_reached(self._takeoff_alt_m, tel):
            if tel.mode is FlightMode.HOLD:  # PX4 holds when its takeoff is done
                self._to(Phase.HOLDING, "takeoff done")
            elif self._want is None:  # ArduPilot stays in GUIDED: hold once there
                self._request(FlightMode.HOLD, "takeoff altitude reached")
        elif phase is Phase.FAILSAFE and self._pilot_has_it():
            return  # the pilot flies; hand-back: Hold selected, then a hold command
        if tel.mode is FlightMode.UNKNOWN:
            return
        expected = expected_modes(self.lifecycle.phase, self._offboard_engaged,
                                  self.settings.mavlink.flavour)
        if expected and self._want is not None:
            expected |= {self._want}  # on its way there at our request
        if pilot_took_over(now, tel.mode, expected, self._mode_changed_at,
                           self.settings.failsafe.mode_change_grace_s):
            stall = self._stream_stall(now)
            if stall is not None and tel.mode in _STOP_MODES and phase is Phase.IN_FORMATION:
                self._autopilot_left_offboard(tel.mode, stall)
            else:
                self._took_over(f"mode changed to {tel.mode} by another hand")

    def _stream_stall(self, now: float) -> float | None:
        """How long our setpoint stream last stalled past the autopilot's own timeout, if
        it is stalled now or it stalled within ``offboard_loss_window_s``; else None."""
        fs = self.settings.failsafe
        if self._setpoint_at is not None and now - self._setpoint_at >= (
                fs.autopilot_offboard_timeout_s):
            return now - self._setpoint_at
        if self._stall is not None and now - self._stall[0] <= fs.offboard_loss_window_s:
            return self._stall[1]
        return None

    def _autopilot_left_offboard(self, mode: FlightMode, stall_s: float) -> None:
        """The autopilot's offboard-loss failsafe, after our stream stalled: it flies
        ``mode`` now. Not a pilot's hand, so the ground's commands are still taken (it can
        land the UAV); the companion streams no more and asks for no mode on its own."""
        self.counters["offboard_losses"] += 1
        why = (f"the autopilot left offboard for {mode}: our setpoints stalled {stall_s:.2f} s, "
               f"past its {self.settings.failsafe.autopilot_offboard_timeout_s:g} s timeout")
        log.warning("%s (its failsafe, not a pilot); the companion streams no more", why)
        self._clear_want(why)
        self._to(_PHASE_OF_MODE[mode], why)

    def _took_over(self, why: str) -> None:
        self.counters["pilot_takeovers"] += 1
        self._active.add(Failsafe.PILOT_OVERRIDE)
        self._clear_want(f"a pilot took over: {why}")
        log.warning("pilot took over: %s; the companion stops commanding", why)
        self._to(Phase.FAILSAFE, f"pilot took over: {why}")

    # ---- mission commands ---------------------------------------------------------------

    def _ack(self, command_id: str, result: AckResult, reason: str = "") -> None:
        ack = Ack(command_id=command_id, uav_id=self.settings.uav_id, result=result,
                  reason=reason[:200])
        self._acked[command_id] = ack
        while len(self._acked) > ACKS_KEPT:
            self._acked.popitem(last=False)
        self.counters[f"acks_{result.value}"] += 1
        self.wire.publish_ack(ack)

    def _answer(self, cmd: Command, now: float, wall: float, own: OwnState | None) -> None:
        self.counters["commands"] += 1
        repeat = self._acked.get(cmd.command_id)
        if repeat is not None:
            self.wire.publish_ack(repeat)  # the same answer; the command is not run twice
            return
        if cmd.kind is CommandKind.START_FORMATION and self._column.place is not None:
            self._back_to_ground_plan()
        why = self._refusal(cmd, wall, own)
        if why:
            log.warning("command %s %s refused: %s", cmd.kind, cmd.command_id, why)
            self._ack(cmd.command_id, AckResult.REFUSED, why)
            return
        self._run_command(cmd, now, wall, own)

    def _back_to_ground_plan(self) -> None:
        """A start (the ground's or the operator's word) while flying its own way (home, to a
        clear column) means the ground's plan, the one the operator sees: back to it."""
        received = self.wire.plan.get()
        if received is not None:
            log.info("start of the formation: back to the ground's plan from its own way")
            self._adopt_plan(received.body.plan, received.body.origin)

    def _refusal(self, cmd: Command, wall: float, own: OwnState | None) -> str:
        """Why ``cmd`` cannot be done now ('' if it can): :func:`companion.refusals.refusal`."""
        stamp = self._target.stamp if self._target is not None else None
        return refusal(cmd, CommandContext(
            uav_id=self.settings.uav_id, sensor=self.settings.sensor,
            flavour=self.settings.mavlink.flavour, phase=self.lifecycle.phase,
            mode=self._mode, pilot_has_it=self._pilot_has_it(),
            link_up=self._link is LinkVerdict.UP, plan=self._plan,
            slot=None if self._geometry is None else self._geometry.slot,
            target_fresh=self._target_watch.verdict(wall, stamp) is TargetVerdict.FRESH,
            has_position=own is not None))

    def _run_command(self, cmd: Command, now: float, wall: float, own: OwnState | None) -> None:
        kind, phase, cid = cmd.kind, self.lifecycle.phase, cmd.command_id
        if kind is not CommandKind.START_FORMATION:
            self._asked_at = now
        if kind is CommandKind.ARM:
            if phase is Phase.ARMED:
                self._ack(cid, AckResult.ACCEPTED)
            else:
                self.worker.submit(Job(JobKind.ARM, command_id=cid))
        elif kind is CommandKind.TAKEOFF:
            assert cmd.altitude_m is not None
            self.worker.submit(Job(JobKind.TAKEOFF, altitude_m=cmd.altitude_m, command_id=cid))
        elif kind is CommandKind.START_FORMATION:
            if phase is Phase.IN_FORMATION:
                self._ack(cid, AckResult.ACCEPTED)
            else:
                self._start_formation(now, f"command {cid}", cid)
        elif kind is CommandKind.HOLD and self._pilot_has_it():
            self._active.discard(Failsafe.PILOT_OVERRIDE)
            self._to(Phase.HOLDING, f"handed back by the pilot (command {cid})")
            self._ack(cid, AckResult.ACCEPTED)
        elif kind is CommandKind.HOLD:
            self._stop_with(FlightMode.HOLD, f"command {cid}", cid)
        elif kind is CommandKind.RETURN:
            if not self._return_home(now, f"command {cid}", own, cid):
                self._stop_checked(self._column.return_mode, f"command {cid}", wall, own, cid)
        elif phase in AIRBORNE or phase is Phase.FAILSAFE:  # land, abort: brake, then land
            self._stop_checked(FlightMode.LAND, f"command {cid} ({kind})", wall, own, cid)
        elif phase in (Phase.ARMED, Phase.LANDED):
            self.worker.submit(Job(JobKind.DISARM, command_id=cid))
        else:
            self._ack(cid, AckResult.ACCEPTED)  # already on the ground and disarmed

    def _stop_with(self, mode: FlightMode, reason: str, command_id: str | None) -> None:
        if self.lifecycle.phase is _PHASE_OF_MODE[mode] and self._mode is mode and (
                self._want is None):
            if command_id is not None:
                self._ack(command_id, AckResult.ACCEPTED)
            return
        self._request(mode, reason, command_id)

    def _stop_checked(self, mode: FlightMode, reason: str, wall: float, own: OwnState | None,
                      command_id: str | None = None) -> None:
        """Land straight down, or return (the autopilot's RTL: up to its return altitude,
        home, down), unless a UAV heard is in the way in this one's column, below it for a
        land, above it for a return (:mod:`companion.landing`): then hold where it is, said
        and counted once until the column clears (a failsafe asks every tick), a command
        refused with it. Already doing so, or without its own position: as asked."""
        blocked = "" if mode in (self._mode, self._want) else self._column.blocked_by(
            mode, None if own is None else own.position, self._neighbours, wall)
        if not blocked:
            self._column.held = False
            self._stop_with(mode, reason, command_id)
            return
        if command_id is not None or not self._column.held:
            self.counters[f"{mode}_column_blocked"] += 1
            log.warning("%s: %s: holding instead", reason, blocked)
        self._column.held = True
        if command_id is not None:
            self._ack(command_id, AckResult.REFUSED, f"{blocked}: holding instead")
        if self._want is not FlightMode.HOLD and not (
                self.lifecycle.phase is Phase.HOLDING and self._mode is FlightMode.HOLD):
            self._request(FlightMode.HOLD, f"{reason}: {blocked}")

    def _return_home(self, now: float, reason: str, own: OwnState | None,
                     command_id: str | None = None) -> bool:
        """Fly home by the formation law (:meth:`LandingColumn.home_flight`), to land there
        on arrival (:meth:`_stop_when_relocated`), or go on doing so: a command is answered
        at once (the flight is the return under way). False when this return cannot (or
        should not) be flown so: then it is the autopilot's, or, over home, the land."""
        flying = self.lifecycle.phase is Phase.IN_FORMATION
        if not (self._column.homing and flying):
            plan = None if own is None else self._column.home_flight(
                self._plan, own.position, own.velocity)
            if plan is None or self._column.place is None:
                return False
            self.counters["home_flights"] += 1
            log.warning("%s: flying home by the formation law, to %.1f m over the launch "
                        "point (%.1f, %.1f), to land there", reason,
                        self.settings.failsafe.return_altitude_m, *self._column.place[:2])
            self._plan, self._geometry = plan, slot_geometry(plan, self.settings.uav_id)
            self._station = None  # the ground-lost failsafe's station gives way to home
            if not (flying and self._offboard_engaged):
                self._start_formation(now, f"{reason}: home", None)
        if command_id is not None:
            self._ack(command_id, AckResult.ACCEPTED)
        return True

    def _stop_without_ground(self, mode: FlightMode, now: float, wall: float,
                             own: OwnState | None) -> None:
        """The ground-lost failsafe's land or return: from this UAV's column if it is
        clear; if not, once holding, from a clear column of its own
        (:meth:`LandingColumn.relocation`, its present subscriptions kept), on arrival
        (:meth:`_stop_when_relocated`)."""
        if self._column.place is not None and self.lifecycle.phase is Phase.IN_FORMATION:
            return  # on the way there
        self._stop_checked(mode, "ground service gone", wall, own)
        self._relocate_held(mode, "ground service gone", now, wall, own)

    def _relocate_held(self, mode: FlightMode, why: str, now: float, wall: float,
                       own: OwnState | None) -> None:
        """Held in a blocked column, holding: fly to a clear column of its own
        (:meth:`LandingColumn.relocation`), to ``mode`` from there on arrival
        (:meth:`_stop_when_relocated`)."""
        if not (self._column.held and own is not None and self.lifecycle.phase is Phase.HOLDING
                and self._mode is FlightMode.HOLD):
            return
        plan = self._column.relocation(self._plan, own.position, self._neighbours, wall, mode)
        if plan is None or self._column.place is None:
            return  # no attempt left or boxed in: it holds, and its refusal said why
        self.counters["column_relocations"] += 1
        log.warning("%s, column blocked: flying to a clear column at (%.1f, %.1f) to %s from",
                    why, *self._column.place[:2], mode)
        self._plan, self._geometry = plan, slot_geometry(plan, self.settings.uav_id)
        self._start_formation(now, f"{why}: to a clear column", None)

    def _stop_when_relocated(self, now: float, wall: float, own: OwnState | None) -> None:
        """Land or return from the clear column flown to, once there (checked again); home
        with its land held (a UAV landed within ``land_column_m`` of its launch point), go
        round by a clear column: the flight home is its own way, so is the way round, with
        the ground there or not (the ground would wait for it until its return timeout)."""
        if (own is not None and self.lifecycle.phase is Phase.IN_FORMATION
                and self._column.arrived(own.position, own.velocity)):
            where = "home" if self._column.homed else "at a clear column"
            self._stop_checked(self._column.then, where, wall, own)
        if self._column.held and self._column.homed and self._column.place is None:
            self._relocate_held(FlightMode.LAND, "home", now, wall, own)

    # ---- failsafes ----------------------------------------------------------------------

    def _watch_failsafes(self, now: float, wall: float, own: OwnState | None) -> None:
        phase = self.lifecycle.phase
        ours = not self._pilot_has_it() and self._link is LinkVerdict.UP
        ground = self._ground_watch.update(now, self.wire.ground_alive)
        if ground is GroundVerdict.PRESENT:
            self._active.discard(Failsafe.GCS_LOST)
            self._station = None
        elif ours and phase in (Phase.IN_FORMATION, Phase.HOLDING):
            if Failsafe.GCS_LOST not in self._active:
                log.warning("ground service gone: %s", ground)
            self._active.add(Failsafe.GCS_LOST)
            # flying its own way (home, to a clear column) it goes on: the way is its own
            own_way = self._column.place is not None and phase is Phase.IN_FORMATION
            if own_way and ground in (GroundVerdict.KEEP_STATION, GroundVerdict.HOLD):
                pass
            elif ground is GroundVerdict.KEEP_STATION and own is not None and self._station is None:
                self._station = own.position
            elif ground is GroundVerdict.HOLD and phase is Phase.IN_FORMATION:
                self._request(FlightMode.HOLD, "ground service gone")
            elif ground is GroundVerdict.LAND:
                self._stop_without_ground(FlightMode.LAND, now, wall, own)
            elif ground is GroundVerdict.RETURN and not self._return_home(
                    now, "ground service gone", own):
                self._stop_without_ground(self._column.return_mode, now, wall, own)
        self._stop_when_relocated(now, wall, own)
        stale = phase is Phase.IN_FORMATION and self._position_stale(now, own)
        if stale and ours and self._want not in _STOP_MODES:
            self._request(FlightMode.HOLD, "own position stale")
        stamp = self._target.stamp if self._target is not None else None
        target = self._target_watch.verdict(wall, stamp)
        if target is TargetVerdict.FRESH or (self._plan is not None and self._plan.anchored):
            self._active.discard(Failsafe.TARGET_LOST)
        elif phase is Phase.IN_FORMATION:
            self._active.add(Failsafe.TARGET_LOST)
            lost = target in (TargetVerdict.LOST, TargetVerdict.NONE)
            if lost and ours and self._want not in _STOP_MODES:
                self._request(FlightMode.HOLD, f"target estimate {target}")

    # ---- setpoints ----------------------------------------------------------------------

    def _stream(self, now: float, wall: float, own: OwnState) -> None:
        if (self.lifecycle.phase is not Phase.IN_FORMATION or self._link is not LinkVerdict.UP
                or self._pilot_has_it()):
            return
        velocity, yaw = self._setpoint(now, wall, own)
        guarded = guard_setpoint(
            velocity, yaw, own.position, self.settings.limits, self.settings.geofence
        )
        if guarded is None:
            self.counters["setpoints_refused"] += 1
            return
        if guarded.clamped:
            self.counters["setpoints_clamped"] += 1
        self.link.send_velocity_ned(enu_to_ned(guarded.velocity_enu),
                                    yaw_enu_to_ned(guarded.yaw_enu))
        sent = self._mono()
        if self._setpoint_at is not None and (
                sent - self._setpoint_at >= self.settings.failsafe.autopilot_offboard_timeout_s):
            self._stall = (sent, sent - self._setpoint_at)  # the autopilot may have left
        self._setpoint_at = sent
        self.counters["setpoints_sent"] += 1
        if own.fix_at > self._last_fix_at:
            self._last_fix_at = own.fix_at
            self.latency_s.append(sent - own.fix_at)

    def _position_stale(self, now: float, own: OwnState | None) -> bool:
        return own is None or now - own.fix_at > self.settings.failsafe.position_stale_s

    def _setpoint(self, now: float, wall: float, own: OwnState) -> tuple[Vec3, float]:
        """The velocity (ENU) and yaw to send: braking, keeping station, or the formation."""
        zero: Vec3 = (0.0, 0.0, 0.0)
        if (self._want in _STOP_MODES or self._geometry is None or self._plan is None
                or self._position_stale(now, own)):
            return zero, own.yaw
        if self._station is not None:
            gain = self.settings.limits.station_gain_per_s
            return station_velocity(own.position, self._station, gain), own.yaw
        f = self.settings.failsafe
        params = self._late.at(now, self._setpoint_at)
        if params is not self.params:
            self.counters["late_zone_ticks"] += 1
        step = formation_step(
            self.settings.uav_id, own, self._plan, self._geometry, self._target,
            self._neighbours, wall, self.period, params, f.neighbour_stale_s,
            f.autopilot_offboard_timeout_s)
        if step is None:
            return zero, own.yaw
        if step.neighbour_stale:
            self._active.add(Failsafe.NEIGHBOUR_STALE)
            self.counters["neighbour_stale_ticks"] += 1
        else:
            self._active.discard(Failsafe.NEIGHBOUR_STALE)
        if step.silent:
            self.counters["silent_obstacle_ticks"] += 1
        return step.velocity, step.yaw

    # ---- publishing ---------------------------------------------------------------------

    def _publish_state(self, now: float, wall: float, own: OwnState) -> None:
        if own.fix_at <= self._published_fix:
            return
        self._published_fix = own.fix_at
        try:
            state = UavState(
                uav_id=self.settings.uav_id, position=own.position, velocity=own.velocity,
                yaw=own.yaw, stamp=wall - (now - own.fix_at),
            )
        except ValidationError:  # e.g. 100 km from the origin: not a state to publish
            self.counters["states_invalid"] += 1
            if self.counters["states_invalid"] == 1:
                log.exception("own state out of the protocol's ranges (logged once)")
            return
        self.wire.publish_state(state, beacon=Failsafe.GCS_LOST in self._active)

    def failsafe(self) -> Failsafe:
        """The most severe failsafe active now."""
        return worst_failsafe(self._active)

    def _publish_status(self, now: float, tel: Telemetry) -> None:
        self._status_due = now + 1.0 / self.settings.rates.status_hz
        parts = [self.counters, {"transitions": self.lifecycle.transitions,
                                 "mavlink_messages": tel.messages,
                                 "mavlink_bad_data": tel.bad_data},
                 self.wire.dropped(), self.wire.intake(), signing_counters(self.link)]
        if self.detections is not None:
            parts.append(self.detections.counters())
        clock = self.wire.transport.clock
        self.wire.publish_status(uav_status(
            self.settings.uav_id, self.settings.sensor, self.lifecycle.phase, tel, now,
            self._active, None if self._plan is None else self._plan.plan_id,
            round(clock.offset_s, 4) if clock.calibrated else None,
            status_counters(parts, self.latency_s)))
