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

from gcs.fleet import UavRecord
from gcs.mission import Event, Phase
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
def track_line(snap: LiveSnapshot) -> str:
    """The track beside what the plan predicts: ``track tracking sigma 0.71 cm (plan 0.68
    cm), error 0.80 cm``."""
    def cm(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.2f} cm"

    predicted = None if snap.plan is None else snap.plan.figures.predicted_sigma_m
    text = f"   track {snap.track_status} sigma {cm(snap.track_sigma_m)} (plan {cm(predicted)})"
    if snap.truth_error_m is not None:
        text += f", error {cm(snap.truth_error_m)}"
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
    slots = {} if snap.plan is None else {
        s.uav_id: s for s in snap.plan.slots if s.uav_id is not None
    }
    sinr = sinr_by_uav(snap)
    table = Table(expand=False, header_style="bold")
    numbers = ("link s", "err m", "SINR dB", "clock s")
    for col in ("UAV", "sensor", "slot", "lifecycle", "mode", "armed", "link s", "err m",
                "SINR dB", "clock s", "failsafe"):
        table.add_column(col, justify="right" if col in numbers else "left")
    for uid in sorted(snap.uavs):
        rec = snap.uavs[uid]
        st = rec.status
        slot = slots.get(uid)
        err = "-"
        if slot is not None and rec.state is not None and snap.target is not None:
            e = np.linalg.norm(np.asarray(rec.state.position) - snap.target - slot.offset)
            err = f"{e:.2f}"
        online = snap.online.get(uid, False)
        failsafe = "-" if st is None else st.failsafe.value
        table.add_row(
            str(uid),
            "-" if rec.sensor is None else rec.sensor.value,
            "-" if slot is None else str(slot.index),
            Text("offline", "red") if not online else ("-" if st is None else Text(
                st.lifecycle.value + (" (left)" if uid in snap.left else ""),
                "red" if uid in snap.left else "")),
            "-" if st is None else st.mode,
            "-" if st is None else ("yes" if st.armed else "no"),
            "-" if st is None or st.link_age_s is None else f"{st.link_age_s:.2f}",
            err,
            f"{sinr[uid]:.1f}" if uid in sinr else "-",
            _skew(st),
            Text(failsafe, "red") if failsafe not in ("-", "none") else failsafe,
        )
    lines: list[RenderableType] = [head, table]
    for ev in snap.notices[-4:]:
        lines.append(Text(f"t+{ev.t - snap.started:6.1f} s  {ev.reason}", "yellow"))
    return Group(*lines)
