"""The mission as a state machine (pure: time and the fleet's view are arguments).

::

    connect -> plan -> arm -> takeoff -> formation -> track -> land -> done
                                  \\________\\__________\\___ hold <-> (resume: formation)
    any flying phase --operator--> hold | land | return | abort(-> land)
    arm/takeoff timeout ----------> failed (every UAV told to land)

The machine decides, the ground service acts: :meth:`MissionMachine.step` returns
*intents* (make a plan, send a command) that the service carries out, and records every
phase change with its time and reason in :attr:`MissionMachine.events`.

What the machine sees of each UAV is a :class:`UavView` that the service derives from
the companion's status and state messages and from its liveliness token.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gcs.fleet_change import FleetChangeSettings, FleetChangeWatch, Presence
from gcs.landing import LandingSettings, stacked_holds
from protocol.messages import CommandKind, Lifecycle


class Phase(StrEnum):
    CONNECT = "connect"
    PLAN = "plan"
    ARM = "arm"
    TAKEOFF = "takeoff"
    FORMATION = "formation"
    TRACK = "track"
    HOLD = "hold"
    LAND = "land"
    RETURN = "return"
    DONE = "done"
    FAILED = "failed"


FLYING = frozenset({Phase.TAKEOFF, Phase.FORMATION, Phase.TRACK, Phase.HOLD})
ENDED = frozenset({Phase.DONE, Phase.FAILED})


class OperatorWord(StrEnum):
    HOLD = "hold"
    RESUME = "resume"
    LAND = "land"
    RETURN = "return"
    ABORT = "abort"


class MissionSettings(BaseModel):
    """When the mission moves on, and how long it waits (seconds, metres)."""

    model_config = ConfigDict(extra="forbid")

    uavs_expected: int = Field(default=6, ge=1, le=255, description="UAVs to wait for")
    uavs_min: int = Field(default=1, ge=1, le=255, description="fly with at least this many")
    connect_timeout_s: float = Field(default=60.0, gt=0.0)
    arm_timeout_s: float = Field(default=15.0, gt=0.0)
    takeoff_altitude_m: float = Field(default=5.0, gt=0.0, le=120.0)
    takeoff_timeout_s: float = Field(default=40.0, gt=0.0)
    formation_tolerance_m: float = Field(
        default=0.5, gt=0.0, description="every UAV this close to its slot: converged (issue 6)"
    )
    formation_timeout_s: float = Field(
        default=120.0, gt=0.0, description="not converged by then: reported, tracking starts"
    )
    track_duration_s: float = Field(default=60.0, gt=0.0, description="the paper's horizon")
    land_timeout_s: float = Field(default=60.0, gt=0.0)
    return_timeout_s: float = Field(
        default=180.0, gt=0.0,
        description="a return ends in this time, every UAV landed and disarmed, or the "
        "mission fails, s (chosen: a companion flies home by the formation law and lands, "
        "34 s for 24 UAVs; one set to the autopilot's RTL climbs to its return altitude, "
        "PX4's RTL_RETURN_ALT 60 m by default, flies home and descends slowly near the "
        "ground: three times the land's 60 s)",
    )
    rejoin_interval_s: float = Field(
        default=2.0, gt=0.0, description="how often a UAV that came back is told to rejoin"
    )
    replan: FleetChangeSettings = FleetChangeSettings()
    landing: LandingSettings = LandingSettings()

    @model_validator(mode="after")
    def _min_le_expected(self) -> MissionSettings:
        if self.uavs_min > self.uavs_expected:
            raise ValueError(
                f"uavs_min = {self.uavs_min} must be <= uavs_expected = {self.uavs_expected}"
            )
        return self


@dataclass(frozen=True)
class UavView:
    """What the mission needs to know of one UAV."""

    uav_id: int
    online: bool
    lifecycle: Lifecycle | None = None
    armed: bool = False
    landed: bool = True
    at_altitude: bool = False
    slot_error_m: float | None = None
    plannable: bool = True  # its sensor and position are known: it can be given a slot
    position: tuple[float, float, float] | None = None  # ENU m, its newest state's


SAID_OF = 8  # a failure names what this many of the UAVs not down were doing, at most


def _doing(view: UavView | None) -> str:
    """What a UAV not down was doing, for a failure's words."""
    if view is None or not view.online:
        return "offline"
    life = "lifecycle unknown" if view.lifecycle is None else view.lifecycle.value
    return f"{life}, {'armed' if view.armed else 'disarmed'}"


@dataclass(frozen=True)
class MakePlan:
    """Plan for these UAVs, assign them slots, publish; then call ``plan_ready``."""

    uav_ids: tuple[int, ...]


@dataclass(frozen=True)
class Replan:
    """The fleet in flight changed: plan again for these UAVs, keep flying the old plan
    until the new one is published; then call ``replan_ready`` (or ``replan_failed``)."""

    uav_ids: tuple[int, ...]
    reason: str


@dataclass(frozen=True)
class SendCommand:
    kind: CommandKind
    uav_id: int | None = None  # None: every UAV (cmd/all)
    altitude_m: float | None = None


@dataclass(frozen=True)
class SpreadToLand:
    """The mission lands: fly the landing formation first if the formation needs one
    (:mod:`gcs.landing`), then call ``spread_ready``."""


@dataclass(frozen=True)
class Relocate:
    """The UAVs that held over a lower one, every other UAV down: fly them to clear
    columns (:func:`gcs.landing.clear_places`, an anchored plan), then call
    ``relocate_ready``."""

    uav_ids: tuple[int, ...]


Intent = MakePlan | Replan | SpreadToLand | Relocate | SendCommand


@dataclass(frozen=True)
class Event:
    t: float
    phase: Phase
    reason: str


@dataclass
class MissionMachine:
    settings: MissionSettings
    started: float
    phase: Phase = Phase.CONNECT
    since: float = 0.0
    uav_ids: tuple[int, ...] = ()
    converged_at: float | None = None
    converged: bool = False
    aborted: bool = False
    failure: str | None = None
    events: list[Event] = field(default_factory=list)
    notices: list[Event] = field(default_factory=list)
    _lost: set[int] = field(default_factory=set)
    _rejoin_sent: dict[int, float] = field(default_factory=dict)
    no_rejoin: set[int] = field(default_factory=set)  # their autopilot refused: told once
    _armed_reported: bool = False
    members: tuple[int, ...] = ()  # every UAV the mission took off with
    _tracked_s: float = 0.0  # tracking time before a re-plan sent the swarm back to formation
    _replanning: bool = False
    _spread_asked: bool = False  # SpreadToLand out, spread_ready not yet called
    _spreading: bool = False  # flying the landing formation; the land command not yet sent
    _land_sent_at: float = 0.0
    _held_spreading: bool = False  # the operator held the swarm in its landing formation
    held_over: tuple[int, ...] = ()  # held instead of landed: over a UAV below them
    _relocating: bool = False  # the held ones fly to clear columns; their land not yet sent
    _relocation_asked: bool = False  # once per mission: a second hold is the operator's
    _fleet_change: FleetChangeWatch = field(init=False)

    def __post_init__(self) -> None:
        self._fleet_change = FleetChangeWatch(self.settings.replan)
        self.since = self.started
        self.events.append(Event(self.started, self.phase, "mission started"))

    # ---- helpers -----------------------------------------------------------------------

    def _go(self, now: float, phase: Phase, reason: str) -> None:
        self.phase = phase
        self.since = now
        self.events.append(Event(now, phase, reason))

    def _notice(self, now: float, text: str) -> None:
        self.notices.append(Event(now, self.phase, text))

    def _elapsed(self, now: float) -> float:
        return now - self.since

    def _ours(self, fleet: Mapping[int, UavView]) -> list[UavView]:
        return [fleet[i] for i in self.uav_ids if i in fleet]

    def _online_ours(self, fleet: Mapping[int, UavView]) -> list[UavView]:
        return [u for u in self._ours(fleet) if u.online]

    def _start_formation(self, now: float) -> list[Intent]:
        """Each UAV of the plan is told to fly its slot (one without a slot would refuse)."""
        self._rejoin_sent = dict.fromkeys(self.uav_ids, now)
        return [SendCommand(CommandKind.START_FORMATION, u) for u in self.uav_ids]

    def _fail(self, now: float, reason: str) -> list[Intent]:
        self.failure = reason
        self._go(now, Phase.FAILED, reason)
        return [SendCommand(CommandKind.LAND)]

    def _land(self, now: float, reason: str) -> list[Intent]:
        """Land the formation: spread into landing columns first where it needs it."""
        self._go(now, Phase.LAND, reason)
        self._land_sent_at = now
        self._spread_asked = True
        return [SpreadToLand()]

    def spread_ready(self, now: float, spreading: bool) -> list[Intent]:
        """The service published the landing formation (``spreading``) or found that the
        formation's columns are apart already: in the latter case, land now."""
        if self.phase is not Phase.LAND or not self._spread_asked:
            return []
        self._spread_asked = False
        if not spreading:
            return [SendCommand(CommandKind.LAND)]
        self._spreading = True
        self._notice(now, "spreading into landing columns "
                     f"{self.settings.landing.clearance_m:g} m apart before landing")
        return []

    # ---- the operator ------------------------------------------------------------------

    def operator(self, now: float, word: OperatorWord) -> list[Intent]:
        """The operator's word; refused (no intents, a notice) where it does not apply."""
        if self.phase in ENDED:
            self._notice(now, f"'{word.value}' ignored: the mission has ended")
            return []
        flying = self.phase in FLYING or self.phase in (Phase.ARM, Phase.LAND, Phase.RETURN)
        if word is OperatorWord.ABORT:
            self.aborted = True
            if not flying:
                self._go(now, Phase.DONE, "aborted by the operator before take-off")
                return []
            self._go(now, Phase.LAND, "aborted by the operator")
            self._spreading, self._land_sent_at = False, now
            return [SendCommand(CommandKind.ABORT)]
        if not flying:
            self._notice(now, f"'{word.value}' ignored in phase {self.phase.value}")
            return []
        if word is OperatorWord.HOLD:
            if self.phase is not Phase.HOLD:  # a second hold keeps what the first held
                self._held_spreading = self._spreading
            self._spreading = False
            self._go(now, Phase.HOLD, "hold at the operator's word")
            return [SendCommand(CommandKind.HOLD)]
        if word is OperatorWord.RESUME:
            if self.phase is not Phase.HOLD:
                self._notice(now, "'resume' ignored: not holding")
                return []
            if self._held_spreading:  # the published plan is the landing formation
                self._held_spreading = False
                self._go(now, Phase.LAND, "landing resumed by the operator")
                self._spreading, self._land_sent_at = True, now
                return self._start_formation(now)
            self._go(now, Phase.FORMATION, "resumed by the operator")
            self.no_rejoin.clear()  # the operator's word: every UAV is asked again
            return self._start_formation(now)
        if word is OperatorWord.LAND:
            if self.phase in (Phase.FORMATION, Phase.TRACK):  # flying the plan: spread
                return self._land(now, "land at the operator's word")
            self._go(now, Phase.LAND, "land at the operator's word")
            self._spreading, self._land_sent_at = False, now
            return [SendCommand(CommandKind.LAND)]
        self._go(now, Phase.RETURN, "return at the operator's word")
        return [SendCommand(CommandKind.RETURN)]

    # ---- the plan ----------------------------------------------------------------------

    def plan_ready(self, now: float, uav_ids: tuple[int, ...]) -> list[Intent]:
        """The service planned and assigned slots to ``uav_ids``: arm them."""
        if self.phase is not Phase.PLAN:
            return []
        self.uav_ids = self.members = tuple(sorted(uav_ids))
        self._go(now, Phase.ARM, f"plan published for UAVs {list(self.uav_ids)}")
        return [SendCommand(CommandKind.ARM, u) for u in self.uav_ids]

    def plan_failed(self, now: float, reason: str) -> list[Intent]:
        self.failure = reason
        self._go(now, Phase.FAILED, f"planning failed: {reason}")
        return []

    def resume(self, now: float, phase: Phase, uav_ids: tuple[int, ...], elapsed_s: float,
               converged: bool) -> list[Intent]:
        """Take over a mission a ground service that died was flying (:mod:`gcs.resume`):
        carry on in ``phase`` with the plan's UAVs, ``elapsed_s`` of it already done. No
        command now: UAVs still in formation are left alone, those that fell back to hold
        are told to rejoin by the next steps."""
        if self.phase is not Phase.CONNECT or phase not in FLYING:
            self._notice(now, f"cannot resume into {phase.value} from {self.phase.value}")
            return []
        self.uav_ids = self.members = tuple(sorted(uav_ids))
        self.converged = converged
        self._go(now, phase, f"resumed after a ground service restart: UAVs "
                 f"{list(self.uav_ids)}, {elapsed_s:.0f} s into {phase.value}")
        self.since = now - elapsed_s
        return []

    def replan_ready(self, now: float, uav_ids: tuple[int, ...], reason: str) -> list[Intent]:
        """The re-plan of a changed fleet is published: every UAV of it flies its new slot."""
        self._replanning = False
        if self.phase not in (Phase.FORMATION, Phase.TRACK):
            return []  # the operator or the clock moved on meanwhile: the new plan waits
        if self.phase is Phase.TRACK:
            self._tracked_s += now - self.since
        self.uav_ids = tuple(sorted(uav_ids))
        self.converged = False
        self._go(now, Phase.FORMATION, f"re-planned for UAVs {list(self.uav_ids)} ({reason})")
        return self._start_formation(now)

    def replan_failed(self, now: float, reason: str) -> list[Intent]:
        self._replanning = False
        self._notice(now, f"re-planning failed, the formation flies on: {reason}")
        return []

    # ---- time passes -------------------------------------------------------------------

    def step(self, now: float, fleet: Mapping[int, UavView]) -> list[Intent]:
        s = self.settings
        self._watch_losses(now, fleet)
        if self.phase is Phase.CONNECT:
            armed = sorted(u.uav_id for u in fleet.values() if u.online and u.armed)
            if armed:
                # A restarted ground service never re-commands a fleet that is flying.
                if not self._armed_reported:
                    self._armed_reported = True
                    self._notice(now, f"UAVs {armed} are already armed: no new mission "
                                 "starts until they have landed (infoswarm land)")
                return []
            online = tuple(sorted(u.uav_id for u in fleet.values()
                                  if u.online and u.plannable))
            if len(online) >= s.uavs_expected:
                self._go(now, Phase.PLAN, f"{len(online)} UAVs online")
                return [MakePlan(online)]
            if self._elapsed(now) >= s.connect_timeout_s:
                if len(online) >= s.uavs_min:
                    self._go(now, Phase.PLAN, f"connect timeout: flying the {len(online)} online")
                    return [MakePlan(online)]
                return self._fail(now, f"only {len(online)} UAVs online after "
                                       f"{s.connect_timeout_s:.0f} s (need {s.uavs_min})")
            return []
        ours = self._online_ours(fleet)
        if self.phase is Phase.ARM:
            if ours and len(ours) == len(self.uav_ids) and all(u.armed for u in ours):
                self._go(now, Phase.TAKEOFF, "every UAV armed")
                return [SendCommand(CommandKind.TAKEOFF, u, s.takeoff_altitude_m)
                        for u in self.uav_ids]
            if self._elapsed(now) >= s.arm_timeout_s:
                return self._fail(now, "not every UAV armed in time: "
                                       f"{[u.uav_id for u in ours if not u.armed]} did not")
            return []
        if self.phase is Phase.TAKEOFF:
            if ours and len(ours) == len(self.uav_ids) and all(u.at_altitude for u in ours):
                self._go(now, Phase.FORMATION, "every UAV at take-off altitude")
                return self._start_formation(now)
            if self._elapsed(now) >= s.takeoff_timeout_s:
                return self._fail(now, "not every UAV reached take-off altitude in time")
            return []
        if self.phase in (Phase.FORMATION, Phase.TRACK):
            change = self._fleet_change.wanted(now, frozenset(self.uav_ids),
                                               frozenset(self.members), {
                u: Presence(v.online, v.armed and not v.landed) for u, v in fleet.items()
            })
            if change is not None and not self._replanning and change[0]:
                self._replanning = True
                return [Replan(*change)]
            intents = self._rejoin(now, fleet)
            if self.phase is Phase.FORMATION:
                errors = [u.slot_error_m for u in ours]
                if ours and all(e is not None and e <= s.formation_tolerance_m for e in errors):
                    self.converged, self.converged_at = True, now
                    self._go(now, Phase.TRACK, "every UAV within "
                             f"{s.formation_tolerance_m} m of its slot")
                elif self._elapsed(now) >= s.formation_timeout_s:
                    self._go(now, Phase.TRACK, "formation not reached in time; tracking anyway")
            elif self._tracked_s + self._elapsed(now) >= s.track_duration_s:
                return [*intents, *self._land(now, f"tracked for {s.track_duration_s:.0f} s")]
            return intents
        if self.phase is Phase.LAND and self._spreading:
            return self._spread_step(now, ours, fleet)
        if self.phase in (Phase.LAND, Phase.RETURN) and self._relocating:
            return self._relocate_step(now, ours, fleet)
        if self.phase in (Phase.LAND, Phase.RETURN):
            down = [u for u in self._ours(fleet) if u.landed and not u.armed]
            if len(down) == len(self.uav_ids):
                self._go(now, Phase.DONE, "every UAV landed and disarmed")
            elif self._relocation_due(fleet):
                self._relocation_asked = True
                return [Relocate(self.held_over)]
            elif now - max(self.since, self._land_sent_at) >= (
                    s.land_timeout_s if self.phase is Phase.LAND else s.return_timeout_s):
                missing = sorted(set(self.uav_ids) - {u.uav_id for u in down})
                held = [u for u in missing if u in self.held_over]
                others = [u for u in missing if u not in self.held_over]
                why = ("held over a UAV below them, not landed" if self.phase is Phase.LAND
                       else "held under a UAV above them, not returned")
                doing = "; ".join(f"{u}: {_doing(fleet.get(u))}" for u in others[:SAID_OF])
                more = f"; {len(others) - SAID_OF} more" if len(others) > SAID_OF else ""
                self.failure = "; ".join(
                    ([f"UAVs {others} not seen landed and disarmed in time ({doing}{more})"]
                     if others else [])
                    + ([f"UAVs {held} {why}"] if held else []))
                self._go(now, Phase.FAILED, self.failure)
            return []
        return []

    def _spread_step(self, now: float, ours: list[UavView],
                     fleet: Mapping[int, UavView]) -> list[Intent]:
        """Flying the landing formation: land when every UAV is in its column (or the
        time is up, or a UAV cannot fly it). The landing formation is anchored (flown
        about a fixed point, without a target estimate: :func:`gcs.landing.landing_plan`),
        so a UAV holding, in the target-lost failsafe say, is told to join it."""
        land = self.settings.landing
        errors = [u.slot_error_m for u in ours]
        reached = all(e is not None and e <= land.tolerance_m for e in errors)
        away = len(ours) < len(self.uav_ids) or any(
            u.lifecycle not in (Lifecycle.IN_FORMATION, Lifecycle.HOLDING)
            or (u.lifecycle is Lifecycle.HOLDING and u.uav_id in self.no_rejoin)
            for u in ours)
        spent = now - self._land_sent_at
        if not (reached or away or spent >= land.timeout_s):
            return self._rejoin(now, fleet)
        self._spreading, self._land_sent_at = False, now
        if reached:
            self._notice(now, f"in landing columns after {spent:.1f} s: landing")
            return [SendCommand(CommandKind.LAND)]
        if away:
            self._notice(now, "a UAV is not flying the landing formation: landing now")
        else:
            worst = max((e for e in errors if e is not None), default=math.nan)
            self._notice(now, f"landing formation not reached in {land.timeout_s:.0f} s "
                         f"(worst {worst:.1f} m from its column): landing anyway")
        return self._land_unspread(now, ours)

    def _land_unspread(self, now: float, ours: list[UavView]) -> list[Intent]:
        """Land from where the UAVs are, each straight down, but none onto another: one
        stacked over a lower UAV (or a landed one) holds (:func:`gcs.landing.stacked_holds`),
        the operator is told, and it moves to a clear column once the others are down
        (:meth:`_relocation_due`). Without every flying UAV's position, all land (each
        companion still checks its own column)."""
        flying = [u for u in ours if not u.landed]
        if any(u.position is None for u in flying):
            return [SendCommand(CommandKind.LAND)]
        held = stacked_holds(
            {u.uav_id: u.position for u in flying if u.position is not None},
            {u.uav_id: u.position for u in ours if u.landed and u.position is not None},
            self.settings.landing.stacked_m)
        if not held:
            return [SendCommand(CommandKind.LAND)]
        self.held_over = tuple(sorted({*self.held_over, *held}))
        self._notice(now, f"UAVs {held} hold instead of landing: each is within "
                     f"{self.settings.landing.stacked_m:g} m across of a UAV below it; "
                     "they move to clear columns once the others are down")
        return [SendCommand(CommandKind.HOLD if u in held else CommandKind.LAND, u)
                for u in self.uav_ids]

    def _relocation_due(self, fleet: Mapping[int, UavView]) -> bool:
        """Landing (or returning), some UAVs held over a lower one (under a higher one),
        holding, and every other one down: the held ones can move to clear columns without
        meeting a UAV still landing."""
        if (self.phase not in (Phase.LAND, Phase.RETURN) or self._relocation_asked
                or not self.held_over):
            return False
        for uid in self.uav_ids:
            u = fleet.get(uid)
            if u is None or not u.online:
                return False
            if uid in self.held_over:
                if not (u.lifecycle is Lifecycle.HOLDING and u.armed and not u.landed
                        and u.position is not None):
                    return False
            elif not (u.landed and not u.armed):
                return False
        return True

    def relocate_ready(self, now: float, moved: bool, why: str = "",
                       in_place: tuple[int, ...] = ()) -> list[Intent]:
        """The service published the clear columns of the held UAVs (``moved``), or found
        none (``why``): they fly there, or stay held for the operator. Those of
        ``in_place`` are in a clear column already (the UAVs they held for are gone): they
        land (return) from where they are."""
        if self.phase not in (Phase.LAND, Phase.RETURN):
            return []
        held = list(self.held_over)
        if not moved:
            self._notice(now, f"UAVs {held} stay held: {why}; land them by hand")
            return []
        kind, then = ((CommandKind.LAND, "land") if self.phase is Phase.LAND
                      else (CommandKind.RETURN, "return"))
        there = [u for u in held if u in in_place]
        out: list[Intent] = [SendCommand(kind, u) for u in there]
        if there:
            self._notice(now, f"UAVs {there} are in clear columns where they hold: {then}")
        move = [u for u in held if u not in in_place]
        self.held_over = tuple(move)  # a refusal now names them again
        self._land_sent_at = now
        if not move:
            return out
        self._relocating = True
        self._rejoin_sent.update(dict.fromkeys(move, now))
        self._notice(now, f"UAVs {move} fly to columns {self.settings.landing.clearance_m:g} m "
                     f"clear of every other UAV, then {then}")
        return [*out, *(SendCommand(CommandKind.START_FORMATION, u) for u in move)]

    def _relocate_step(self, now: float, ours: list[UavView],
                       fleet: Mapping[int, UavView]) -> list[Intent]:
        """The held UAVs fly to their clear columns: land (return) them when there (or the
        time is up, or one cannot fly there; the companion's own column check still holds)."""
        land = self.settings.landing
        moving = [u for u in ours if u.uav_id in self.held_over]
        reached = bool(moving) and all(
            u.slot_error_m is not None and u.slot_error_m <= land.tolerance_m for u in moving)
        away = len(moving) < len(self.held_over) or any(
            u.lifecycle not in (Lifecycle.IN_FORMATION, Lifecycle.HOLDING) for u in moving)
        spent = now - self._land_sent_at
        if not (reached or away or spent >= land.timeout_s):
            return self._rejoin(now, fleet)
        held, self.held_over = self.held_over, ()  # a refusal now names them again
        self._relocating, self._land_sent_at = False, now
        kind, doing = ((CommandKind.LAND, "landing") if self.phase is Phase.LAND
                       else (CommandKind.RETURN, "returning"))
        self._notice(now, f"UAVs {list(held)} in clear columns after {spent:.1f} s: {doing}"
                     if reached else f"UAVs {list(held)} not in clear columns after "
                     f"{spent:.1f} s: {doing} anyway (each checks its own column)")
        return [SendCommand(kind, u) for u in held]

    def held_by_companion(self, uav_id: int) -> None:
        """UAV ``uav_id`` refused a land (a UAV below it in its column) or a return (a UAV
        above it), it holds instead (``companion.control.column``). If it is still not down
        at the landing's (return's) timeout, the mission fails saying so."""
        if uav_id not in self.held_over:
            self.held_over = tuple(sorted({*self.held_over, uav_id}))

    def _watch_losses(self, now: float, fleet: Mapping[int, UavView]) -> None:
        for uid in self.uav_ids:
            view = fleet.get(uid)
            online = view is not None and view.online
            if not online and uid not in self._lost:
                self._lost.add(uid)
                self._notice(now, f"UAV {uid} lost (its companion is gone)")
            elif online and uid in self._lost:
                self._lost.discard(uid)
                self._notice(now, f"UAV {uid} is back")

    def _rejoin(self, now: float, fleet: Mapping[int, UavView]) -> list[Intent]:
        """A UAV of ours that is airborne but not flying the formation is told to rejoin."""
        out: list[Intent] = []
        for u in self._online_ours(fleet):
            idle = u.lifecycle in (Lifecycle.HOLDING, Lifecycle.READY, Lifecycle.ARMED)
            if not (idle and u.armed and not u.landed) or u.uav_id in self.no_rejoin:
                continue
            last = self._rejoin_sent.get(u.uav_id, -1e18)
            if now - last >= self.settings.rejoin_interval_s:
                self._rejoin_sent[u.uav_id] = now
                self._notice(now, f"UAV {u.uav_id} told to rejoin the formation")
                out.append(SendCommand(CommandKind.START_FORMATION, u.uav_id))
        return out

    @property
    def lost(self) -> frozenset[int]:
        return frozenset(self._lost)
