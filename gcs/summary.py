"""The mission summary, computed from the mission log alone (pure).

The ground service writes every message it sees to the log and computes its closing
summary from that log with :func:`summarize`; ``infoswarm report LOG`` calls the same
function, so a replayed log gives the same summary.

Definitions (sampled on the states the ground service received, at the control rate):

- slot error of UAV i at time t: ``|p_i(t) - (p_t(t) + r_i)|``, with ``p_t(t)`` the ground
  service's target estimate extrapolated to t and ``r_i`` the slot's planned offset;
- time to converge: from the start of the ``formation`` phase to the first frame where
  every assigned UAV's slot error is within the tolerance;
- worst slot error while tracking: the largest slot error over the ``track`` phase;
- minimum separation: the smallest distance between two UAVs in any frame of the flight;
- E_total: ``sum_i integral |a_i|^2 dt`` with ``a_i`` the finite difference of the
  velocities the UAV reported (the acceleration it really got, spec "Flight control").
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gcs.missionlog import LogKind, LogRecord

FRAME_S = 0.1  # states are gathered into frames of this length to compare UAVs in time


@dataclass
class MissionSummary:
    uavs: list[int] = field(default_factory=list)
    plan_id: str | None = None
    phases: list[tuple[float, str, str]] = field(default_factory=list)
    outcome: str = "unknown"
    duration_s: float = 0.0
    tolerance_m: float = 0.5
    time_to_converge_s: float | None = None
    worst_tracking_error_m: float | None = None
    mean_tracking_error_m: float | None = None
    min_separation_m: float | None = None
    e_total: float = 0.0
    failsafes_seen: list[str] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    landed_disarmed: dict[int, bool] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _target_at(targets: list[tuple[float, np.ndarray, np.ndarray]], stamps: list[float],
               t: float) -> np.ndarray:
    """The latest estimate stamped at or before ``t``, extrapolated at constant velocity."""
    k = max(0, bisect.bisect_right(stamps, t) - 1)
    stamp, pos, vel = targets[k]
    return np.asarray(pos + vel * (t - stamp))


def summarize(records: Iterable[LogRecord], tolerance_m: float = 0.5) -> MissionSummary:
    s = MissionSummary(tolerance_m=tolerance_m)
    offsets: dict[int, np.ndarray] = {}
    targets: list[tuple[float, np.ndarray, np.ndarray]] = []
    states: dict[int, list[tuple[float, np.ndarray, np.ndarray]]] = defaultdict(list)
    last_status: dict[int, dict[str, Any]] = {}
    failsafes: set[str] = set()
    t0: float | None = None
    t_end = 0.0
    for rec in records:
        t0 = rec.t if t0 is None else t0
        t_end = max(t_end, rec.t)
        b = rec.body
        if rec.kind is LogKind.PLAN:
            plan = b.get("plan", b)
            s.plan_id = plan.get("plan_id")
            offsets = {
                int(sl["uav_id"]): np.asarray(sl["offset"], dtype=float)
                for sl in plan["slots"] if sl.get("uav_id") is not None
            }
            s.uavs = sorted(offsets)
        elif rec.kind is LogKind.TARGET:
            targets.append((float(b["stamp"]), np.asarray(b["position"], dtype=float),
                            np.asarray(b["velocity"], dtype=float)))
        elif rec.kind is LogKind.STATE:
            states[int(b["uav_id"])].append((float(b["stamp"]),
                                             np.asarray(b["position"], dtype=float),
                                             np.asarray(b["velocity"], dtype=float)))
        elif rec.kind is LogKind.STATUS:
            last_status[int(b["uav_id"])] = b
            if b.get("failsafe", "none") != "none":
                failsafes.add(f"uav {b['uav_id']}: {b['failsafe']}")
        elif rec.kind is LogKind.EVENT:
            s.phases.append((rec.t, str(b["phase"]), str(b["reason"])))
        elif rec.kind is LogKind.NOTICE:
            s.notices.append(str(b["reason"]))
    s.duration_s = t_end - (t0 or t_end)
    s.failsafes_seen = sorted(failsafes)
    if s.phases:
        last = s.phases[-1][1]
        s.outcome = "success" if last == "done" else last
    for uid in s.uavs:
        st = last_status.get(uid)
        s.landed_disarmed[uid] = bool(
            st is not None and not st["armed"] and st["lifecycle"] in ("landed", "ready")
        )
    _kinematics(s, states)
    if offsets and targets:
        targets.sort(key=lambda x: x[0])
        _slot_errors(s, states, offsets, targets)
    return s


def _frames(states: dict[int, list[tuple[float, np.ndarray, np.ndarray]]]
            ) -> dict[int, dict[int, np.ndarray]]:
    """frame index -> uav -> the last position reported in that frame."""
    frames: dict[int, dict[int, np.ndarray]] = defaultdict(dict)
    for uid, seq in states.items():
        for stamp, pos, _ in seq:
            frames[math.floor(stamp / FRAME_S)][uid] = pos
    return frames


def _kinematics(s: MissionSummary,
                states: dict[int, list[tuple[float, np.ndarray, np.ndarray]]]) -> None:
    energy = 0.0
    for seq in states.values():
        seq.sort(key=lambda x: x[0])
        for (ta, _, va), (tb, _, vb) in itertools.pairwise(seq):
            dt = tb - ta
            if 1e-4 < dt < 1.0:  # skip duplicates and gaps (a lost link is not a pulse)
                energy += float(np.sum((vb - va) ** 2)) / dt
    s.e_total = energy
    best = math.inf
    for frame in _frames(states).values():
        if len(frame) < 2:
            continue
        p = np.array(list(frame.values()))
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        d[np.diag_indices(len(p))] = np.inf
        best = min(best, float(d.min()))
    s.min_separation_m = None if math.isinf(best) else best


def _phase_window(s: MissionSummary, name: str) -> tuple[float, float] | None:
    for k, (t, phase, _) in enumerate(s.phases):
        if phase == name:
            end = s.phases[k + 1][0] if k + 1 < len(s.phases) else math.inf
            return t, end
    return None


def _slot_errors(s: MissionSummary,
                 states: dict[int, list[tuple[float, np.ndarray, np.ndarray]]],
                 offsets: dict[int, np.ndarray],
                 targets: list[tuple[float, np.ndarray, np.ndarray]]) -> None:
    frames = _frames(states)
    formation = _phase_window(s, "formation")
    track = _phase_window(s, "track")
    tracking: list[float] = []
    stamps = [tr[0] for tr in targets]
    for k in sorted(frames):
        frame = frames[k]
        t = (k + 1) * FRAME_S
        if not all(u in frame for u in offsets):
            continue
        p_t = _target_at(targets, stamps, t)
        errs = [float(np.linalg.norm(frame[u] - (p_t + offsets[u]))) for u in offsets]
        if (formation and s.time_to_converge_s is None and t >= formation[0]
                and max(errs) <= s.tolerance_m):
            s.time_to_converge_s = t - formation[0]
        if track and track[0] <= t < track[1]:
            tracking.extend(errs)
    if tracking:
        s.worst_tracking_error_m = max(tracking)
        s.mean_tracking_error_m = float(np.mean(tracking))
