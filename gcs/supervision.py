"""Supervision: what every UAV does, against what the mission asked of it (pure).

The mission machine (:mod:`gcs.mission`) moves the mission on; the supervisor watches the
UAVs of the plan and says, at once, when one of them *left the formation* without the
ground's word (architecture.md, "Supervision"):

- it is silent (its companion's liveliness token is gone or its status is stale), or its
  state stream (50 Hz) stopped for ``silent_after_s``: a partitioned UAV is reported after
  1 s, not after the 3 s status timeout;
- its lifecycle is not the one the phase wants (``in_formation`` while forming and
  tracking, ``holding`` in ``hold``);
- its autopilot is not in the mode the phase wants (offboard / GUIDED while forming and
  tracking: the companion streams, the autopilot does not follow);
- while tracking, its slot error stays above ``slot_error_bound_m`` for
  ``slot_error_for_s``.

A phase change that asks for another lifecycle or mode is the ground's word: the UAVs get
``settle_s`` to follow it before a lifecycle or mode that differs counts (forming to
tracking asks nothing new). Each departure is reported once, when it starts
(:class:`Departure`), and its end once (the UAV is back); :attr:`Supervisor.departures`
keeps every one for the summary. The clock is the caller's (``now`` arguments).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

from pydantic import BaseModel, ConfigDict, Field

from gcs.fleet import UavRecord
from gcs.mission import Phase, UavView
from protocol.messages import Lifecycle

OFFBOARD_MODE = "offboard"  # UavStatus.mode of PX4 offboard and ArduPilot GUIDED alike


class SupervisionSettings(BaseModel):
    """When a UAV counts as out of the formation (seconds, metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    slot_error_bound_m: float = Field(
        default=3.0, gt=0.0, le=1000.0,
        description="while tracking, a slot error above this (for slot_error_for_s) is a "
        "UAV out of its slot; the demo's converged formation flies within 0.5 m "
        "(formation_tolerance_m), 3 m is 'a few metres' (issue 12), well inside d_sep = 2 m "
        "of a neighbour's slot only when the formation is spread",
    )
    slot_error_for_s: float = Field(
        default=1.0, ge=0.0, le=60.0,
        description="how long the slot error must stay above the bound (a gust is not a "
        "departure); 1 s keeps the report within the 2 s of issue 12",
    )
    settle_s: float = Field(
        default=6.0, ge=0.0, le=120.0,
        description="after a phase change the UAVs have this long to take the lifecycle and "
        "mode it wants: offboard needs 0.5 s of stream and, if refused, retries with longer "
        "leads (companion mode keeping, about 4.5 s for the first three attempts)",
    )
    d_sep_m: float = Field(
        default=2.0, gt=0.0, le=50.0,
        description="the demo's verdict fails when two UAVs come closer than this, m (the "
        "spec's d_sep, which the companions keep: control.d_sep_m; not the planner's slot "
        "spacing, which a flown plan sets wider, gcs.settings.FLOWN_SLOT_SPACING_M)",
    )
    silent_after_s: float = Field(
        default=1.0, gt=0.0, le=60.0,
        description="a UAV of the plan whose newest state (50 Hz) is older than this is "
        "silent (the status, at 2 Hz, goes stale only after status_timeout_s, 3 s): issue "
        "12's 2 s to report a formation that dissolved holds for a partition too",
    )
    tracking_error_bound_m: float = Field(
        default=3.0, gt=0.0, le=1000.0,
        description="the demo's verdict fails when the worst slot error while tracking "
        "exceeds this (issue 12: 'a few metres')",
    )
    separation_clear_m: float = Field(
        default=0.5, ge=0.0, le=50.0,
        description="two UAVs that came closer than d_sep_m are apart again once they are "
        "d_sep_m plus this apart (chosen: a pair hovering about d_sep is one breach, not one "
        "a tick; gcs.separation)",
    )
    separation_state_age_s: float = Field(
        default=0.25, gt=0.0, le=5.0,
        description="the separation watch compares two UAVs only when both newest states are "
        "at most this old (chosen: over 10 periods of 50 Hz, carried forward at their "
        "velocities; an older state says little of where a UAV is; gcs.separation)",
    )


@dataclass(frozen=True)
class Want:
    """What a phase asks of every UAV of the plan."""

    lifecycle: Lifecycle
    mode: str | None  # None: any mode the companion chose for that lifecycle
    in_slot: bool  # slot error bounded


WANTS: dict[Phase, Want] = {
    Phase.FORMATION: Want(Lifecycle.IN_FORMATION, OFFBOARD_MODE, in_slot=False),
    Phase.TRACK: Want(Lifecycle.IN_FORMATION, OFFBOARD_MODE, in_slot=True),
    Phase.HOLD: Want(Lifecycle.HOLDING, None, in_slot=False),
}
"""The phases supervised; the others have their own timeouts in the mission machine."""


@dataclass(frozen=True)
class Departure:
    """UAV ``uav_id`` left the formation at ``t`` (``back_at``: when it came back)."""

    t: float
    uav_id: int
    phase: Phase
    why: str
    back_at: float | None = None

    @property
    def text(self) -> str:
        return f"UAV {self.uav_id} left the formation without the ground's word: {self.why}"


@dataclass(frozen=True)
class Observed:
    """One UAV as the supervisor sees it: the mission's view and the autopilot's mode."""

    view: UavView | None
    mode: str | None
    state_age_s: float | None = None  # how old its newest state is (None: none yet)


@dataclass
class Supervisor:
    settings: SupervisionSettings = field(default_factory=SupervisionSettings)
    departures: list[Departure] = field(default_factory=list)
    _phase: Phase | None = None
    _phase_since: float = 0.0
    _open: dict[int, int] = field(default_factory=dict)  # uav -> index in departures
    _far_since: dict[int, float] = field(default_factory=dict)
    _seen: set[int] = field(default_factory=set)  # heard online at least once

    def observe(
        self, now: float, phase: Phase, uav_ids: Sequence[int], uavs: Mapping[int, Observed]
    ) -> list[Departure]:
        """Compare the plan's UAVs with what ``phase`` wants; the departures that started
        or ended now (an ended one has ``back_at`` set)."""
        want = WANTS.get(phase)
        if phase is not self._phase:
            before = None if self._phase is None else WANTS.get(self._phase)
            if want is None or before is None or (want.lifecycle, want.mode) != (
                    before.lifecycle, before.mode):
                self._phase_since = now  # a new word: time to follow it (not forming->tracking)
            self._phase = phase
            self._far_since.clear()
        if want is None:
            return []  # not supervised: the machine's timeouts watch it; nothing opens or ends
        changes: list[Departure] = []
        for uid in uav_ids:
            why = self._why_out(now, want, uid, uavs.get(uid))
            k = self._open.get(uid)
            if why is not None and k is None:
                dep = Departure(now, uid, phase, why)
                self._open[uid] = len(self.departures)
                self.departures.append(dep)
                changes.append(dep)
            elif why is None and k is not None:
                done = replace(self.departures[k], back_at=now)
                self.departures[k] = done
                del self._open[uid]
                changes.append(done)
        return changes

    def _why_out(self, now: float, want: Want, uid: int, seen: Observed | None) -> str | None:
        view = None if seen is None else seen.view
        settled = now - self._phase_since >= self.settings.settle_s
        if view is None or not view.online:
            if uid in self._seen or settled:  # a ground just restarted has not heard it yet
                return "silent (its companion is gone or its status is stale)"
            return None
        self._seen.add(uid)
        age = None if seen is None else seen.state_age_s
        if age is not None and age > self.settings.silent_after_s:
            return f"silent (no state for {age:.1f} s)"
        if settled and view.lifecycle is not want.lifecycle:
            got = "unknown" if view.lifecycle is None else view.lifecycle.value
            return f"lifecycle {got}, the phase '{self._phase}' wants {want.lifecycle.value}"
        if settled and want.mode is not None and seen is not None and seen.mode != want.mode:
            return f"autopilot mode {seen.mode}, the phase '{self._phase}' wants {want.mode}"
        if want.in_slot and view.slot_error_m is not None:
            bound = self.settings.slot_error_bound_m
            if view.slot_error_m <= bound:
                self._far_since.pop(uid, None)
            else:
                since = self._far_since.setdefault(uid, now)
                if now - since >= self.settings.slot_error_for_s:
                    return (f"slot error {view.slot_error_m:.1f} m above {bound:.1f} m for "
                            f"{now - since:.1f} s")
        return None

    @property
    def out(self) -> frozenset[int]:
        """The UAVs out of the formation now."""
        return frozenset(self._open)


def observed(views: Mapping[int, UavView], records: Mapping[int, UavRecord],
             now: float | None = None) -> dict[int, Observed]:
    """The supervisor's input from the fleet registry's views and records (``now``: the
    registry's clock, for the states' age; None: not judged)."""
    out = {}
    for uid, view in views.items():
        rec = records.get(uid)
        status = None if rec is None else rec.status
        age = None if rec is None or now is None else rec.state_age(now)
        out[uid] = Observed(view, None if status is None else status.mode, age)
    return out


def notice_body(dep: Departure) -> dict[str, object]:
    """The extra fields of a departure's notice in the mission log (read by the summary)."""
    if dep.back_at is None:
        return {"uav_id": dep.uav_id, "left_formation": dep.why}
    return {"uav_id": dep.uav_id, "back_in_formation": True}


OWN_WAYS: dict[str, str] = {
    "column_relocations": "its column was blocked by a UAV below it: it flies to a clear "
    "column of its own and lands (or returns) from there",
}
"""The companion's status counters that say it took a way of its own the ground did not
ask for (:mod:`companion.landing`), with the words told to the operator when one rises."""


@dataclass
class OwnWays:
    """Tells, once per rise, what a companion decided on its own (:data:`OWN_WAYS`)."""

    _seen: dict[tuple[int, str], int] = field(default_factory=dict)

    def observe(self, records: Mapping[int, UavRecord]) -> list[str]:
        """The notices of every counter of :data:`OWN_WAYS` that rose since the last call
        (a counter first seen above zero rose: a ground that starts late still tells)."""
        out = []
        for uid, rec in sorted(records.items()):
            if rec.status is None:
                continue
            counters = rec.status.counters
            for name, words in OWN_WAYS.items():
                n = counters.get(name, 0)
                if n > self._seen.get((uid, name), 0):
                    out.append(f"UAV {uid}: {words} ({name} {n})")
                self._seen[(uid, name)] = n
        return out
