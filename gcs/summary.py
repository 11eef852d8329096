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
- minimum separation: the smallest distance between two UAVs at one instant of the flight
  (at each reported state, the others' positions interpolated between theirs);
- E_total: ``sum_i integral |a_i|^2 dt`` with ``a_i`` the finite difference of the
  velocities the UAV reported (the acceleration it really got, spec "Flight control");
- the loops' rate in a phase: each UAV's states stamped in the phase over its length, the
  median UAV's. Beside the share of late intervals it says how much of the time they
  cover: a loop that runs slow sends fewer intervals, so its late ones weigh less in a
  share over the whole flight than the time they took (at 48 UAVs on the demo's machine,
  48 % of the intervals from the formation on were late, and the loops ticked at 14 and
  12 Hz in the formation and tracking phases, 78 % of whose intervals were late).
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
import numpy.typing as npt

from gcs.missionlog import LogKind, LogRecord
from gcs.perception_summary import PerceptionFigures, perception_figures, phase_windows
from infoswarm.columns import LANDING_VARIANT

Array = npt.NDArray[np.float64]
FRAME_S = 0.1  # states are gathered into frames of this length to compare UAVs in time
SEPARATION_GAP_S = 0.5  # no position is interpolated across a longer silence


@dataclass
class Flight:
    """What a mission log holds, gathered per UAV (time-ordered)."""

    plan_id: str | None = None
    offsets: dict[int, Array] = field(default_factory=dict)  # uav -> slot offset, ENU m
    sensors: dict[int, str] = field(default_factory=dict)  # uav -> "camera" | "lidar"
    targets: list[tuple[float, Array, Array]] = field(default_factory=list)  # stamp, p, v
    states: dict[int, list[tuple[float, Array, Array]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    last_status: dict[int, dict[str, Any]] = field(default_factory=dict)
    failsafes: set[str] = field(default_factory=set)
    phases: list[tuple[float, str, str]] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    departures: list[tuple[float, str]] = field(default_factory=list)  # gcs.supervision
    intake: dict[str, dict[str, Any]] = field(default_factory=dict)  # the ground's, last record
    t0: float | None = None
    t_end: float = 0.0

    def phase_window(self, name: str) -> tuple[float, float] | None:
        for k, (t, phase, _) in enumerate(self.phases):
            if phase == name:
                end = self.phases[k + 1][0] if k + 1 < len(self.phases) else math.inf
                return t, end
        return None

    def frames(self) -> dict[int, dict[int, Array]]:
        """Frame index -> UAV -> the last position it reported in that frame."""
        frames: dict[int, dict[int, Array]] = defaultdict(dict)
        for uid, seq in self.states.items():
            for stamp, pos, _ in seq:
                frames[math.floor(stamp / FRAME_S)][uid] = pos
        return frames

    def slot_errors(self) -> tuple[Array, Array, list[int]]:
        """Times (s, absolute), errors ``(T, M)`` (m) of the assigned UAVs, their ids;
        only frames in which every assigned UAV reported."""
        ids = sorted(self.offsets)
        if not ids or not self.targets:
            return np.zeros(0), np.zeros((0, len(ids))), ids
        stamps = [tr[0] for tr in self.targets]
        times, rows = [], []
        frames = self.frames()
        for k in sorted(frames):
            frame = frames[k]
            if not all(u in frame for u in ids):
                continue
            t = (k + 1) * FRAME_S
            j = max(0, bisect.bisect_right(stamps, t) - 1)
            stamp, pos, vel = self.targets[j]
            p_t = pos + vel * (t - stamp)
            rows.append([float(np.linalg.norm(frame[u] - (p_t + self.offsets[u]))) for u in ids])
            times.append(t)
        return np.asarray(times), np.asarray(rows).reshape(-1, len(ids)), ids


def collect(records: Iterable[LogRecord]) -> Flight:
    f = Flight()
    for rec in records:
        f.t0 = rec.t if f.t0 is None else f.t0
        f.t_end = max(f.t_end, rec.t)
        b = rec.body
        if rec.kind is LogKind.PLAN:
            plan = b.get("plan", b)
            if plan.get("variant") == LANDING_VARIANT:
                continue  # the columns it lands from (gcs.landing), not the formation flown
            f.plan_id = plan.get("plan_id")
            slots = [sl for sl in plan["slots"] if sl.get("uav_id") is not None]
            f.offsets = {int(sl["uav_id"]): np.asarray(sl["offset"], dtype=float) for sl in slots}
            f.sensors = {int(sl["uav_id"]): str(sl["sensor"]) for sl in slots}
        elif rec.kind is LogKind.TARGET:
            f.targets.append((float(b["stamp"]), np.asarray(b["position"], dtype=float),
                              np.asarray(b["velocity"], dtype=float)))
        elif rec.kind is LogKind.STATE:
            f.states[int(b["uav_id"])].append((float(b["stamp"]),
                                               np.asarray(b["position"], dtype=float),
                                               np.asarray(b["velocity"], dtype=float)))
        elif rec.kind is LogKind.STATUS:
            f.last_status[int(b["uav_id"])] = b
            if b.get("failsafe", "none") != "none":
                f.failsafes.add(f"uav {b['uav_id']}: {b['failsafe']}")
        elif rec.kind is LogKind.EVENT:
            f.phases.append((rec.t, str(b["phase"]), str(b["reason"])))
        elif rec.kind is LogKind.INTAKE:
            f.intake = b
        elif rec.kind is LogKind.NOTICE:
            f.notices.append(str(b["reason"]))
            if "left_formation" in b:
                f.departures.append((rec.t, str(b["reason"])))
    f.targets.sort(key=lambda x: x[0])
    for seq in f.states.values():
        seq.sort(key=lambda x: x[0])
    return f


@dataclass
class MissionSummary:
    uavs: list[int] = field(default_factory=list)
    sensors: dict[int, str] = field(default_factory=dict)  # uav -> "camera" | "lidar" (plan)
    plan_id: str | None = None
    phases: list[tuple[float, str, str]] = field(default_factory=list)
    outcome: str = "unknown"
    failure: str | None = None  # why the mission failed or stopped short, in its own words
    left_formation: list[str] = field(default_factory=list)  # "t+12.3 s UAV 2 left ..."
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
    state_interval_p50_ms: float | None = None
    state_interval_p99_ms: float | None = None
    missed_ticks: float | None = None  # fraction of state intervals over 1.5 periods
    loop_rate_hz: dict[str, float] = field(default_factory=dict)  # phase -> the median UAV's
    ground_intake: dict[str, dict[str, Any]] = field(default_factory=dict)  # GroundService.intake
    perception: PerceptionFigures = field(default_factory=PerceptionFigures)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "reasons": self.reasons()}

    def reasons(self) -> list[str]:
        """Why the mission did not succeed (empty: it did): the failure, the departures."""
        out = []
        if self.outcome != "success":
            out.append(self.failure or f"the mission ended in phase '{self.outcome}'")
        if self.left_formation:
            out.append(f"{len(self.left_formation)} departure(s) from the formation without "
                       f"the ground's word, the first: {self.left_formation[0]}")
        return out


def summarize(records: Iterable[LogRecord], tolerance_m: float = 0.5) -> MissionSummary:
    recs = list(records)
    s = summarize_flight(collect(recs), tolerance_m)
    s.perception = perception_figures(recs)
    return s


def summarize_flight(f: Flight, tolerance_m: float = 0.5) -> MissionSummary:
    s = MissionSummary(tolerance_m=tolerance_m, plan_id=f.plan_id, uavs=sorted(f.offsets),
                       sensors={u: f.sensors[u] for u in sorted(f.sensors)},
                       phases=list(f.phases), notices=list(f.notices),
                       failsafes_seen=sorted(f.failsafes))
    s.duration_s = f.t_end - (f.t0 if f.t0 is not None else f.t_end)
    if f.phases:
        _, last, reason = f.phases[-1]
        s.outcome = "success" if last == "done" else last
        if last == "failed":
            s.failure = reason
        elif last != "done":
            s.failure = (f"the mission stopped in phase '{last}' (the ground service left its "
                         "loop: timeout, Ctrl-C three times or SIGTERM)")
    t0 = f.phases[0][0] if f.phases else (f.t0 or 0.0)
    s.left_formation = [f"t+{t - t0:.1f} s {text}" for t, text in f.departures]
    for uid in s.uavs:
        st = f.last_status.get(uid)
        s.landed_disarmed[uid] = bool(
            st is not None and not st["armed"] and st["lifecycle"] in ("landed", "ready")
        )
    s.e_total = _energy(f)
    s.ground_intake = f.intake
    _loop_timing(s, f)
    s.loop_rate_hz = loop_rates(f)
    s.min_separation_m = min_separation(f)
    times, errors, _ = f.slot_errors()
    formation, track = f.phase_window("formation"), f.phase_window("track")
    if formation is not None and len(times):
        ok = (times >= formation[0]) & (errors.max(axis=1) <= tolerance_m)
        if ok.any():
            s.time_to_converge_s = float(times[np.argmax(ok)] - formation[0])
    if track is not None and len(times):
        inside = (times >= track[0]) & (times < track[1])
        if inside.any():
            s.worst_tracking_error_m = float(errors[inside].max())
            s.mean_tracking_error_m = float(errors[inside].mean())
    return s


def state_intervals(f: Flight) -> dict[int, Array]:
    """Each UAV's intervals (s) between consecutive state stamps, from the formation phase
    on (empty without one)."""
    start = f.phase_window("formation")
    if start is None:
        return {}
    out = {}
    for uav, seq in f.states.items():
        stamps = np.array([st[0] for st in seq if st[0] >= start[0]])
        if stamps.size > 1:
            out[uav] = np.diff(stamps)
    return out


CONTROL_PERIOD_S = 0.02  # the companions' control period (companion.control.rate_hz 50)


def late_intervals(
    intervals: Array, period_s: float = CONTROL_PERIOD_S
) -> npt.NDArray[np.bool_]:
    """Which state intervals are late: over 1.5 control periods (a fix that got no tick)."""
    return intervals > 1.5 * period_s


def _loop_timing(s: MissionSummary, f: Flight, period_s: float = CONTROL_PERIOD_S) -> None:
    """How regularly the companions' 50 Hz loops published, seen from the ground: the
    intervals between consecutive state stamps of each UAV, from the formation phase on."""
    gaps = state_intervals(f)
    if not gaps:
        return
    d = np.concatenate(list(gaps.values()))
    s.state_interval_p50_ms = float(np.percentile(d, 50) * 1e3)
    s.state_interval_p99_ms = float(np.percentile(d, 99) * 1e3)
    s.missed_ticks = float(np.mean(late_intervals(d, period_s)))


RATE_PHASES = ("formation", "track", "land")  # the phases flown with the control law


def loop_rates(f: Flight) -> dict[str, float]:
    """Per phase of ``RATE_PHASES`` flown, the states per second each UAV sent while in it
    (every stretch of it: a re-plan goes back to formation), the median UAV's."""
    out: dict[str, float] = {}
    phases = [(t, phase) for t, phase, _ in f.phases]
    stamps = [np.sort([st[0] for st in seq]) for seq in f.states.values()]
    for name in RATE_PHASES:
        windows = [(a, min(b, f.t_end)) for a, b in phase_windows(phases, name)]
        length = sum(b - a for a, b in windows)
        if length <= 0.0 or not stamps:
            continue
        rates = [sum(int(np.searchsorted(s, b) - np.searchsorted(s, a)) for a, b in windows)
                 / length for s in stamps]
        out[name] = float(np.median(rates))
    return out


def missed_share(intake: dict[str, dict[str, Any]], stream: str) -> float | None:
    """The share of ``stream``'s messages sent to the ground that it never accepted (lost
    on the way or refused: their sequence numbers skipped), from
    :meth:`gcs.service.GroundService.intake`; None without a record of it."""
    got = intake.get(stream)
    if not got:
        return None
    accepted, missed = int(got.get("accepted", 0)), int(got.get("missed", 0))
    return missed / (accepted + missed) if accepted + missed else None


def _energy(f: Flight) -> float:
    energy = 0.0
    for seq in f.states.values():
        for (ta, _, va), (tb, _, vb) in itertools.pairwise(seq):
            dt = tb - ta
            if 1e-4 < dt < 1.0:  # skip duplicates and gaps (a lost link is not a pulse)
                energy += float(np.sum((vb - va) ** 2)) / dt
    return energy


def min_separation(f: Flight) -> float | None:
    """The smallest distance between two UAVs at the same instant: at each state a UAV
    reported, the others' positions interpolated linearly between theirs (never across a
    silence longer than ``SEPARATION_GAP_S``).

    Distances between two tracks that are linear between their states are smallest at a
    state of one of them or within a step of both; the latter is at most
    ``(v_rel dt)^2 / 8d`` below (0.1 mm at 2 m/s relative, 20 ms steps, 2 m). Not the
    frames' last positions: two states in one frame can be most of a frame apart in time,
    and a pair flying past each other then looks up to a metre closer or further than it
    ever was (measured, 48 UAVs with late loops: 1.84 m between positions 69 ms apart,
    where the flight's closest pair at one instant was 2.16 m apart). Not a grid either: on
    a 20 ms grid the same flight gave 2.21 m, on a 1 ms grid 2.16 m."""
    tracks = [(np.array([st[0] for st in seq]), np.array([st[1] for st in seq]))
              for seq in f.states.values() if len(seq) > 1]
    best = math.inf
    for j, (tj, pj) in enumerate(tracks):
        for k, (tk, pk) in enumerate(tracks):
            if k == j:
                continue
            i = np.searchsorted(tk, tj, side="right")  # tk[i - 1] <= t < tk[i]
            inside = (i > 0) & (i < tk.size)
            i, t = i[inside], tj[inside]
            a, b = tk[i - 1], tk[i]
            near = b - a <= SEPARATION_GAP_S
            if not near.any():
                continue
            i, t, a, b = i[near], t[near], a[near], b[near]
            w = ((t - a) / np.where(b > a, b - a, 1.0))[:, None]
            there = pk[i - 1] + w * (pk[i] - pk[i - 1])
            here = pj[np.flatnonzero(inside)[near]]
            best = min(best, float(np.linalg.norm(there - here, axis=1).min()))
    return None if math.isinf(best) else best
