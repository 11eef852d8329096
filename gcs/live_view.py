"""The operator's live view during a mission (rich): one table row per UAV.

:func:`render` is a pure function of a :class:`LiveSnapshot`, so the view is tested
without a terminal; the ground service's loop builds the snapshot and hands the
renderable to ``rich.live.Live``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from gcs.fleet import SLOW_LOOP_HZ, UavRecord
from gcs.mission import Event, Phase
from gcs.perception_summary import LATE_TOLD
from gcs.planning.comms import plan_sinr
from gcs.planning.settings import CommsSettings
from infoswarm.domain.plan import Plan
from protocol.messages import UavStatus


@dataclass(frozen=True)
class LiveSnapshot:
    now: float
    started: float
    phase: Phase
    plan: Plan | None
    target: np.ndarray | None  # estimated target position now, ENU m
    uavs: dict[int, UavRecord]
    online: dict[int, bool]
    notices: tuple[Event, ...]
    comms: CommsSettings
    left: frozenset[int] = frozenset()  # UAVs out of the formation (gcs.supervision)
    track_status: str = "none"  # gcs.target_feed.TrackStatus: none, cued, tracking, lost
    track_sigma_m: float | None = None  # the estimate's sqrt(trace P_pos), m
    truth_error_m: float | None = None  # |estimate - truth| now (simulation only), m
    late_share: float | None = None  # of the last 10 s's detections, dropped as late


def sinr_by_uav(snap: LiveSnapshot) -> dict[int, float]:
    """Each assigned UAV's planning SINR (|h|^2 = 1) on the plan's graph, where they are now."""
    if snap.plan is None:
        return {}
    ids = [s.uav_id for s in snap.plan.slots]
    states = [snap.uavs.get(i) if i is not None else None for i in ids]
    if any(r is None or r.state is None for r in states):
        return {}
    pos = np.array([r.state.position for r in states if r is not None and r.state is not None])
    m = len(ids)
    adj = np.zeros((m, m), dtype=bool)
    for i, j in snap.plan.edges:
        adj[i, j] = adj[j, i] = True
    fig = plan_sinr(pos, adj, snap.comms)
    return {int(uid): db for uid, db in zip(ids, fig.per_uav_db, strict=True) if uid is not None}


SKEW_WARN_S = 0.1  # a clock this far off mission time is shown in yellow (NTP keeps ms)


def _skew(st: UavStatus | None) -> Text | str:
    """The companion computer's clock minus mission time (protocol.clocks), signed."""
    if st is None or st.clock_offset_s is None:
        return "-"
    off = st.clock_offset_s
    return Text(f"{off:+.3f}", "yellow" if abs(off) > SKEW_WARN_S else "")


def _loop(hz: float | None) -> Text | str:
    """A loop's rate, in yellow under ``SLOW_LOOP_HZ``."""
    if hz is None:
        return "-"
    return Text(f"{hz:.0f}", "yellow" if hz < SLOW_LOOP_HZ else "")


FULL_TABLE_UP_TO = 12
"""Swarms up to this size get a row per UAV; larger ones a summary line and the rows that
need the operator: every UAV offline or in a failsafe, then the worst slot errors, up to
this many rows (issue 11: the operator's view at 48)."""


@dataclass(frozen=True)
class _Row:
    uid: int
    cells: tuple[str | Text, ...]
    online: bool
    failsafe: str  # "-" (no status yet), "none", or the failsafe
    lifecycle: str
    err: float | None  # m from its slot
    left: bool = False  # out of the formation (gcs.supervision)
    loop_hz: float | None = None  # its states a second

    @property
    def alarm(self) -> bool:
        return not self.online or self.left or self.failsafe not in ("-", "none")


def _rows(snap: LiveSnapshot) -> list[_Row]:
    slots = {} if snap.plan is None else {
        s.uav_id: s for s in snap.plan.slots if s.uav_id is not None
    }
    sinr = sinr_by_uav(snap)
    out: list[_Row] = []
    for uid in sorted(snap.uavs):
        rec = snap.uavs[uid]
        st = rec.status
        slot = slots.get(uid)
        err: float | None = None
        if slot is not None and rec.state is not None and snap.target is not None:
            err = float(np.linalg.norm(np.asarray(rec.state.position) - snap.target - slot.offset))
        online = snap.online.get(uid, False)
        failsafe = "-" if st is None else st.failsafe.value
        lifecycle = "offline" if not online else ("-" if st is None else st.lifecycle.value)
        left = uid in snap.left
        loop_hz = rec.loop_rate(snap.now)
        out.append(_Row(uid, (
            str(uid),
            "-" if rec.sensor is None else rec.sensor.value,
            "-" if slot is None else str(slot.index),
            Text("offline", "red") if not online else (lifecycle if st is None else Text(
                lifecycle + (" (left)" if left else ""), "red" if left else "")),
            "-" if st is None else st.mode,
            "-" if st is None else ("yes" if st.armed else "no"),
            "-" if st is None or st.link_age_s is None else f"{st.link_age_s:.2f}",
            _loop(loop_hz),
            "-" if err is None else f"{err:.2f}",
            f"{sinr[uid]:.1f}" if uid in sinr else "-",
            _skew(st),
            Text(failsafe, "red") if failsafe not in ("-", "none") else failsafe,
        ), online, failsafe, lifecycle, err, left, loop_hz))
    return out


def _shown(rows: list[_Row]) -> list[_Row]:
    """All rows for a small swarm; else the alarms (all of them), then the worst errors."""
    if len(rows) <= FULL_TABLE_UP_TO:
        return rows
    alarms = [r for r in rows if r.alarm]
    rest = sorted((r for r in rows if not r.alarm),
                  key=lambda r: -1.0 if r.err is None else r.err, reverse=True)
    keep = {r.uid for r in alarms + rest[:max(0, FULL_TABLE_UP_TO - len(alarms))]}
    return [r for r in rows if r.uid in keep]


def _summary(rows: list[_Row]) -> Text:
    by_phase: dict[str, int] = {}
    for r in rows:
        by_phase[r.lifecycle] = by_phase.get(r.lifecycle, 0) + 1
    errs = sorted(r.err for r in rows if r.err is not None)
    line = Text(f"{len(rows)} UAVs: ")
    line.append(", ".join(f"{n} {p}" for p, n in sorted(by_phase.items(), key=lambda x: -x[1])))
    alarms = sum(r.alarm for r in rows)
    line.append(f"   failsafe/offline {alarms}", "red" if alarms else "green")
    if errs:
        line.append(f"   slot error median {errs[len(errs) // 2]:.2f} m, max {errs[-1]:.2f} m")
    rates = sorted(r.loop_hz for r in rows if r.loop_hz is not None and r.online)
    if rates:
        median = rates[len(rates) // 2]
        line.append(f"   loops median {median:.0f} Hz, slowest {rates[0]:.0f}",
                    "yellow" if median < SLOW_LOOP_HZ else "")
    return line


def track_line(snap: LiveSnapshot) -> str:
    """The track beside what the plan predicts: ``track tracking sigma 0.71 cm (plan 0.68
    cm), error 0.80 cm``."""
    def cm(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.2f} cm"

    predicted = None if snap.plan is None else snap.plan.figures.predicted_sigma_m
    text = f"   track {snap.track_status} sigma {cm(snap.track_sigma_m)} (plan {cm(predicted)})"
    if snap.truth_error_m is not None:
        text += f", error {cm(snap.truth_error_m)}"
    if snap.late_share is not None and snap.late_share >= LATE_TOLD:
        text += f", {100 * snap.late_share:.0f}% of detections too late to fuse"
    return text


def render(snap: LiveSnapshot) -> RenderableType:
    elapsed = snap.now - snap.started
    head = Text.assemble(
        ("phase ", "bold"), (snap.phase.value, "bold cyan"), f"   t+{elapsed:6.1f} s",
    )
    if snap.target is not None:
        x, y, z = snap.target
        head.append(f"   target ({x:6.1f}, {y:6.1f}, {z:5.1f}) m ENU")
    head.append(track_line(snap))
    rows = _rows(snap)
    shown = _shown(rows)
    table = Table(expand=False, header_style="bold")
    numbers = ("link s", "loop Hz", "err m", "SINR dB", "clock s")
    for col in ("UAV", "sensor", "slot", "lifecycle", "mode", "armed", "link s", "loop Hz",
                "err m", "SINR dB", "clock s", "failsafe"):
        table.add_column(col, justify="right" if col in numbers else "left")
    for r in shown:
        table.add_row(*r.cells)
    lines: list[RenderableType] = [head]
    if len(shown) < len(rows):
        lines.append(_summary(rows))
    lines.append(table)
    if len(shown) < len(rows):
        lines.append(Text(f"{len(rows) - len(shown)} more UAVs, none in a failsafe, left or "
                          "offline, each closer to its slot than those above", "dim"))
    for ev in snap.notices[-4:]:
        lines.append(Text(f"t+{ev.t - snap.started:6.1f} s  {ev.reason}", "yellow"))
    return Group(*lines)
