"""Taking a mission over after the ground service restarted (pure: the log is an argument).

A restarted ground service that starts from ``connect`` plans nothing while any UAV is
armed (it never re-commands a fleet that is flying), and the swarm then lands on its
ground-lost failsafe. Given the mission log of the service that died
(``infoswarm launch --resume LOG``), it takes the mission over instead:
:func:`resume_point` reads the plan being flown, the phase and how long that phase had
run when the log stopped; the service serves the same plan again (same ``plan_id``: the
companions keep their slots, nothing is re-planned), and the mission machine carries on in
that phase, telling the UAVs that fell back to hold to rejoin.

Only the flying phases that fly the plan are taken over (``formation``, ``track``,
``hold``); a log that ended before take-off, while landing, or with the mission over
gives None (start a new mission; the companions' failsafes land what is in the air).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from gcs.mission import Phase
from gcs.missionlog import LogKind, LogRecord
from protocol.messages import PlanMessage

RESUMABLE = frozenset({Phase.FORMATION, Phase.TRACK, Phase.HOLD})


@dataclass(frozen=True)
class ResumePoint:
    plan: PlanMessage
    phase: Phase
    elapsed_s: float  # how long the phase had run when the log stopped
    uav_ids: tuple[int, ...]
    converged: bool  # the formation had been reached (the track phase started so)
    log_end: float  # the last record's time


def resume_point(records: Iterable[LogRecord]) -> ResumePoint | None:
    plan: PlanMessage | None = None
    phase: tuple[float, Phase] | None = None
    converged = False
    end = 0.0
    for rec in records:
        end = max(end, rec.t)
        if rec.kind is LogKind.PLAN:
            plan = PlanMessage.model_validate(rec.body)
        elif rec.kind is LogKind.EVENT:
            try:
                p = Phase(rec.body["phase"])
            except (KeyError, ValueError):
                continue
            phase = (rec.t, p)
            if p is Phase.TRACK and "within" in str(rec.body.get("reason", "")):
                converged = True
    if plan is None or phase is None or phase[1] not in RESUMABLE:
        return None
    ids = tuple(sorted(s.uav_id for s in plan.plan.slots if s.uav_id is not None))
    return ResumePoint(plan, phase[1], max(0.0, end - phase[0]), ids, converged, end)
