"""A mission log played back in the console: the frame at any time ``t`` of the flight.

:class:`MissionReplay` reads the log once (:func:`gcs.missionlog.read_log`) into arrays
per UAV and per kind; :meth:`MissionReplay.frame_at` bisects them to what the ground
service knew at ``t`` (each UAV's last state and status, the last plan and estimate, the
phase changes and notices so far, the commands and their acknowledgements) and builds the
same frame as the live console (:func:`gcs.console.view.build_frame`).

What the log does not hold: the tracker's full covariance (the log has each axis' sigma:
the ellipse is drawn axis-aligned) and the planning settings the plan was made with
(``ground_settings.json`` beside the log is used when there, else the defaults: the
achieved log det F then uses the default prior).
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError

from gcs.console.settings import ConsoleSettings
from gcs.console.view import ConsoleInput, TargetView, build_frame
from gcs.fleet import RATE_WINDOW_S, UavRecord
from gcs.mission import Event, Phase
from gcs.missionlog import LogKind, ReadStats, read_log
from gcs.planning.settings import PlanSettings
from infoswarm.errors import FieldProblem, SettingsError
from protocol.messages import GeodeticOrigin, PlanMessage, UavState, UavStatus

STATUS_TIMEOUT_S = 3.0  # the ground service's status_timeout_s default: older is offline
TRAIL_POINTS = 300  # at most this many points per trail in a replayed frame

Array = npt.NDArray[np.float64]


@dataclass
class _Series:
    """Records of one kind (per UAV) in time order: times and their bodies."""

    t: list[float] = field(default_factory=list)
    bodies: list[dict[str, Any]] = field(default_factory=list)

    def at(self, t: float) -> tuple[float, dict[str, Any]] | None:
        k = bisect.bisect_right(self.t, t) - 1
        return None if k < 0 else (self.t[k], self.bodies[k])

    def rate(self, t: float, window: float) -> float | None:
        """Records a second over the ``window`` before ``t`` (the live registry's loop rate,
        :attr:`gcs.fleet.UavRecord.loop_hz`, from the receive times); None before one."""
        k = bisect.bisect_right(self.t, t)
        j = bisect.bisect_right(self.t, t - window)
        if j == 0 and (k == 0 or t - self.t[0] < window):
            return None
        return (k - j) / window


@dataclass
class _Track:
    t: Array
    xyz: Array  # (n, 3)


class MissionReplay:
    mode = "replay"

    def __init__(self, path: Path, settings: ConsoleSettings | None = None) -> None:
        if not path.is_file():
            raise SettingsError([FieldProblem("LOG", str(path), "file not found")])
        self.settings = settings or ConsoleSettings()
        self.path = path
        self.mission = path.parent.name or path.stem
        self.stats = ReadStats()
        self.plan_settings = _plan_settings(path.parent / "ground_settings.json")
        plans: list[tuple[float, PlanMessage]] = []
        targets = _Series()
        truths = _Series()
        states: dict[int, _Series] = {}
        statuses: dict[int, _Series] = {}
        self.events: list[Event] = []
        self.notices: list[Event] = []
        self.commands: list[tuple[float, dict[str, Any]]] = []
        self.acks: list[tuple[float, dict[str, Any]]] = []
        first = last = None
        for rec in read_log(path, self.stats):
            first = rec.t if first is None else min(first, rec.t)
            last = rec.t if last is None else max(last, rec.t)
            b = rec.body
            try:
                if rec.kind is LogKind.STATE:
                    _xyz(b["position"])  # the trails' arrays take only what is a position
                    series = states.setdefault(int(b["uav_id"]), _Series())
                    series.t.append(rec.t)
                    series.bodies.append(b)
                elif rec.kind is LogKind.STATUS:
                    statuses.setdefault(int(b["uav_id"]), _Series()).t.append(rec.t)
                    statuses[int(b["uav_id"])].bodies.append(b)
                elif rec.kind is LogKind.TARGET:
                    targets.t.append(rec.t)
                    targets.bodies.append(b)
                elif rec.kind is LogKind.TRUTH:
                    truths.t.append(rec.t)
                    truths.bodies.append(b)
                elif rec.kind is LogKind.PLAN:
                    plans.append((rec.t, PlanMessage.model_validate(b)))
                elif rec.kind in (LogKind.EVENT, LogKind.NOTICE):
                    ev = Event(rec.t, Phase(b["phase"]), str(b["reason"]))
                    (self.events if rec.kind is LogKind.EVENT else self.notices).append(ev)
                elif rec.kind is LogKind.COMMAND:
                    self.commands.append((rec.t, b))
                elif rec.kind is LogKind.ACK:
                    self.acks.append((rec.t, b))
            except (KeyError, TypeError, ValueError, ValidationError):
                self.stats.malformed += 1
        if first is None or last is None:
            raise SettingsError([FieldProblem("LOG", str(path), "no records in the log")])
        for series in (targets, truths, *states.values(), *statuses.values()):
            _sort(series)
        plans.sort(key=lambda p: p[0])
        self._plan_t = [t for t, _ in plans]
        self._plans = [p for _, p in plans]
        self._targets, self._truths = targets, truths
        self._states, self._statuses = states, statuses
        self._tracks = {
            u: _Track(np.asarray(s.t), np.array([b["position"] for b in s.bodies], dtype=float))
            for u, s in states.items()
        }
        self.t_first = self.events[0].t if self.events else first
        self.t_last = last
        self.started = self.t_first

    # ---- the frame at t -----------------------------------------------------------------

    def input_at(self, t: float) -> ConsoleInput:
        uavs: dict[int, UavRecord] = {}
        online: dict[int, bool] = {}
        for uid in sorted(set(self._states) | set(self._statuses)):
            st = self._states.get(uid)
            ss = self._statuses.get(uid)
            state = status = None
            state_rx = status_rx = None
            if st is not None and (hit := st.at(t)) is not None:
                with _quiet():
                    state_rx, state = hit[0], UavState.model_validate(hit[1])
            if ss is not None and (hit := ss.at(t)) is not None:
                with _quiet():
                    status_rx, status = hit[0], UavStatus.model_validate(hit[1])
            if state is None and status is None:
                continue
            uavs[uid] = UavRecord(uid, alive=True, state=state, state_rx=state_rx,
                                  status=status, status_rx=status_rx,
                                  loop_hz=None if st is None else st.rate(t, RATE_WINDOW_S))
            online[uid] = status_rx is not None and t - status_rx <= STATUS_TIMEOUT_S
        k = bisect.bisect_right(self._plan_t, t) - 1
        pm = self._plans[k] if k >= 0 else None
        target = None
        if (hit := self._targets.at(t)) is not None:
            b = hit[1]
            sig = np.asarray(b.get("position_sigma", (0.0, 0.0, 0.0)), dtype=float)
            target = TargetView(np.asarray(b["position"], dtype=float),
                                np.asarray(b["velocity"], dtype=float), np.diag(sig**2))
        truth_hit = self._truths.at(t)
        truth = None
        if truth_hit is not None:
            x, y, z = (float(v) for v in truth_hit[1]["position"])
            truth = (x, y, z)
        phase = Phase.CONNECT.value
        events = tuple(e for e in self.events if e.t <= t)
        if events:
            phase = events[-1].phase.value
        origin: GeodeticOrigin | None = None if pm is None else pm.origin
        return ConsoleInput(
            mode="replay", mission=self.mission, now=t, started=self.started, phase=phase,
            origin=origin, plan=None if pm is None else pm.plan,
            plan_settings=self.plan_settings, target=target,
            truth=truth,
            uavs=uavs, online=online, events=events,
            notices=tuple(n for n in self.notices if n.t <= t),
        )

    def trails_at(self, t: float) -> dict[str, list[list[float]]]:
        out: dict[str, list[list[float]]] = {}
        for uid, tr in self._tracks.items():
            hi = int(np.searchsorted(tr.t, t, side="right"))
            lo = int(np.searchsorted(tr.t, t - self.settings.trail_s, side="left"))
            if hi <= lo:
                continue
            step = max(1, math.ceil((hi - lo) / TRAIL_POINTS))
            pts = tr.xyz[lo:hi:step]
            out[str(uid)] = np.round(pts, 2).tolist()
        return out

    def commands_at(self, t: float, keep: int = 20) -> list[dict[str, Any]]:
        shown = [(ct, c) for ct, c in self.commands if ct <= t][-keep:]
        ids = {c.get("command_id") for _, c in shown}
        results: dict[str, dict[str, dict[str, str]]] = {}
        for at, a in self.acks:
            if at <= t and a.get("command_id") in ids:
                results.setdefault(a["command_id"], {})[str(a.get("uav_id"))] = {
                    "result": str(a.get("result")), "reason": str(a.get("reason", ""))}
        out = []
        for seq, (ct, c) in enumerate(shown):
            out.append({"seq": seq, "action": c.get("kind"), "uav": c.get("uav_id"),
                        "t": round(ct, 2), "id": c.get("command_id"),
                        "sender": c.get("sender", "gcs"), "expected": [], "done": True,
                        "error": None, "results": results.get(str(c.get("command_id")), {})})
        return out

    def seek(self, t: float) -> dict[str, Any]:
        t = min(max(t, self.t_first), self.t_last) if math.isfinite(t) else self.t_first
        frame = build_frame(self.input_at(t))
        frame["type"] = "frame"
        frame["trails"] = self.trails_at(t)
        frame["commands"] = self.commands_at(t)
        return frame

    # ---- the server's source protocol --------------------------------------------------

    def hello(self) -> list[dict[str, Any]]:
        return [{"type": "replay", "t_first": self.t_first, "t_last": self.t_last,
                 "mission": self.mission,
                 "events": [[e.t, e.phase.value, e.reason] for e in self.events]},
                self.seek(self.t_first)]

    def next_frame(self) -> str | None:
        return None

    def set_clients(self, n: int) -> None:
        return None


class _quiet:
    """A malformed state or status in the log: that UAV shows without it."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> bool:
        return kind is not None and issubclass(kind, ValidationError | KeyError | TypeError)


def _xyz(v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError("a position is three numbers")
    x, y, z = (float(c) for c in v)
    if not all(math.isfinite(c) for c in (x, y, z)):
        raise ValueError("a position is finite")
    return x, y, z


def _sort(series: _Series) -> None:
    if all(a <= b for a, b in zip(series.t, series.t[1:], strict=False)):
        return
    order = sorted(range(len(series.t)), key=series.t.__getitem__)
    series.t = [series.t[k] for k in order]
    series.bodies = [series.bodies[k] for k in order]


def _plan_settings(path: Path) -> PlanSettings:
    if not path.is_file():
        return PlanSettings()
    try:
        raw = json.loads(path.read_text())
        return PlanSettings.model_validate(raw["plan"])
    except (ValueError, KeyError, TypeError, ValidationError):
        return PlanSettings()
