"""Running the ground service: the loop at ``loop_hz``, the live view, the closing summary.

Used by ``infoswarm launch`` (a real fleet) and ``infoswarm demo`` (mock vehicles).
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.logging import RichHandler
from rich.table import Table

from gcs.live_view import FULL_TABLE_UP_TO, render
from gcs.mission import OperatorWord, Phase
from gcs.missionlog import LogKind, MissionLog, read_log
from gcs.perception_summary import perception_rows
from gcs.service import GroundService
from gcs.settings import GroundSettings
from gcs.summary import MissionSummary, missed_share, summarize
from infoswarm.startup import freeze_startup_objects
from protocol.keys import GCS, MissionKeys
from protocol.transport import Transport


@dataclass
class Interrupts:
    """Ctrl-C during a mission: first hold, second land, third leave the loop."""

    count: int = 0
    pending: OperatorWord | None = None
    leave: bool = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if signum == signal.SIGTERM:
            self.leave = True  # a service manager stops us: the companions' failsafes act
            return
        self.count += 1
        if self.count == 1:
            self.pending = OperatorWord.HOLD
        elif self.count == 2:
            self.pending = OperatorWord.LAND
        else:
            self.leave = True


@contextmanager
def interrupts_handled() -> Iterator[Interrupts]:
    state = Interrupts()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    old = {s: signal.signal(s, state.handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield state
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def logs_above_live(console: Console, live: bool) -> Iterator[None]:
    """While the live table is drawn, log lines go through rich, above the table."""
    root = logging.getLogger()
    if not live:
        yield
        return
    saved = root.handlers[:]
    root.handlers = [RichHandler(console=console, show_path=False, rich_tracebacks=False)]
    try:
        yield
    finally:
        root.handlers = saved


def open_transport(settings: GroundSettings) -> Transport:
    keys = MissionKeys(settings.mission, settings.key_root)
    return Transport.open(settings.zenoh, keys, GCS, receive=settings.receive)


def run_mission(
    service: GroundService,
    *,
    live: bool,
    timeout_s: float,
    console: Console | None = None,
    stop: threading.Event | None = None,
    observers: Sequence[Callable[[GroundService], None]] = (),
) -> Phase:
    """Tick the service until the mission ends, ``timeout_s`` passes or ``stop`` is set.
    ``observers`` see the service after each tick (read-only, e.g. the web console)."""
    console = console or Console()
    period = 1.0 / service.settings.loop_hz
    freeze_startup_objects()  # at 48 UAVs a full pass in flight had paused the ground 0.2-0.3 s
    deadline = time.monotonic() + timeout_s
    with interrupts_handled() as intr, logs_above_live(console, live):
        view = Live(render(service.snapshot()), console=console, refresh_per_second=4,
                    transient=False) if live else nullcontext()
        with view:
            next_tick = time.monotonic()
            while not service.finished and time.monotonic() < deadline:
                if intr.leave or (stop is not None and stop.is_set()):
                    break
                if intr.pending is not None:
                    service.operator(intr.pending)
                    intr.pending = None
                service.tick()
                for observe in observers:
                    observe(service)
                if isinstance(view, Live):
                    view.update(render(service.snapshot()))
                next_tick += period
                time.sleep(max(0.0, next_tick - time.monotonic()))
    return service.phase


def close_out(service: GroundService, log: MissionLog, out: Path) -> MissionSummary:
    """Write the summary (computed from the log, as ``infoswarm report`` does), with what
    the ground took in (its last record in the log)."""
    service.log_fusion(service.clock())
    log.write(service.clock(), LogKind.INTAKE, service.intake())
    log.close()
    summary = summarize(read_log(log.path), service.settings.phases.formation_tolerance_m)
    (out / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    write_summary_md(summary, summary.reasons(), out)
    return summary


def write_summary_md(s: MissionSummary, reasons: list[str], out: Path,
                     pictures: tuple[tuple[str, str], ...] = ()) -> None:
    """``summary.md``: the table, the phases, the notices, the verdict and its reasons."""
    lines = ["# Mission summary", "", "| what | value |", "| --- | --- |"]
    lines += [f"| {k} | {v} |" for k, v in summary_rows(s)]
    lines += ["", "Phases:", ""]
    lines += [f"- t+{t - s.phases[0][0]:.1f} s `{p}`: {r}" for t, p, r in s.phases]
    if s.notices:
        lines += ["", "Notices:", ""] + [f"- {n}" for n in s.notices]
    lines += ["", "Verdict: " + ("success" if not reasons else "; ".join(reasons)), ""]
    for title, path in pictures:
        lines += [f"![{title}]({path})", ""]
    (out / "summary.md").write_text("\n".join(lines))


def summary_rows(s: MissionSummary) -> list[tuple[str, str]]:
    def fmt(x: float | None, unit: str) -> str:
        return "-" if x is None else f"{x:.2f} {unit}"

    many = len(s.uavs) > FULL_TABLE_UP_TO  # a swarm said in sums, as the live view does
    rows = [
        ("outcome", s.outcome),
        *([("why", s.failure)] if s.failure else []),
        ("left the formation", _departures_text(s.left_formation, many)),
        ("UAVs flown", (f"{len(s.uavs)}: {id_ranges(s.uavs)}" if many
                        else ", ".join(str(u) for u in s.uavs)) or "-"),
        ("duration", fmt(s.duration_s, "s")),
        (f"time to converge (<= {s.tolerance_m} m)", fmt(s.time_to_converge_s, "s")),
        ("worst slot error while tracking", fmt(s.worst_tracking_error_m, "m")),
        ("mean slot error while tracking", fmt(s.mean_tracking_error_m, "m")),
        ("minimum separation", fmt(s.min_separation_m, "m")),
        ("E_total (sum of integral |a|^2 dt)", f"{s.e_total:.1f} m^2/s^3"),
        ("state interval p50 / p99 (50 Hz loops)",
         "-" if s.state_interval_p50_ms is None else
         f"{s.state_interval_p50_ms:.1f} / {s.state_interval_p99_ms:.1f} ms"),
        ("intervals over 1.5 periods", "-" if s.missed_ticks is None
         else f"{100 * s.missed_ticks:.2f}%"),
        ("states a second per UAV (the loops' rate, 50 Hz)", _rates_text(s.loop_rate_hz)),
        ("taken in by the ground", _intake_text(s.ground_intake)),
        ("failsafes seen", ", ".join(s.failsafes_seen) or "none"),
        ("landed and disarmed", _landed_text(s.landed_disarmed, many)),
    ]
    return rows + perception_rows(s.perception, s.sensors, FULL_TABLE_UP_TO)


PHASE_WORDS = {"formation": "formation", "track": "tracking", "land": "landing"}


def _rates_text(rates: dict[str, float]) -> str:
    """``formation 49.6, tracking 49.5, landing 48.8`` (the median UAV's, per phase)."""
    return ", ".join(f"{PHASE_WORDS.get(p, p)} {r:.1f}" for p, r in rates.items()) or "-"


DEPARTURES_LISTED = 5  # in a large swarm's summary; summary.json has them all


def id_ranges(ids: Iterable[int]) -> str:
    """``0-11, 13, 15-47``: the ids in order, each run of consecutive ones as a range."""
    out: list[str] = []
    run: list[int] = []
    for u in sorted(ids):
        if run and u != run[-1] + 1:
            out.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
            run = []
        run.append(u)
    if run:
        out.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
    return ", ".join(out)


def _departures_text(departures: list[str], many: bool) -> str:
    if not departures:
        return "never"
    if not many or len(departures) <= DEPARTURES_LISTED:
        return "; ".join(departures)
    return ("; ".join(departures[:DEPARTURES_LISTED])
            + f"; and {len(departures) - DEPARTURES_LISTED} more (summary.json)")


def _landed_text(landed: dict[int, bool], many: bool) -> str:
    """Each UAV's yes or NO; in a large swarm ``all 48``, or ``46 of 48; NO: 3, 17``."""
    if not landed:
        return "-"
    if not many:
        return ", ".join(f"{u}: {'yes' if ok else 'NO'}" for u, ok in landed.items())
    no = [u for u, ok in landed.items() if not ok]
    if not no:
        return f"all {len(landed)}"
    return f"{len(landed) - len(no)} of {len(landed)}; NO: {', '.join(str(u) for u in no)}"


def _intake_text(intake: dict[str, dict[str, Any]]) -> str:
    """E.g. ``states 120000 (0.01 % missed); detections 40000 (0.00 % missed, 3 dropped:
    stale 3); statuses 900 (0.00 % missed)``."""
    parts = []
    for name in ("states", "detections", "statuses"):
        got = intake.get(name)
        if not got:
            continue
        share = missed_share(intake, name)
        dropped = sum(got.get("dropped", {}).values())
        parts.append(f"{name} {got['accepted']} ({100 * (share or 0.0):.2f} % missed"
                     + (f", {dropped} dropped: " + ", ".join(
                         f"{c} {n}" for c, n in got["dropped"].items()) if dropped else "")
                     + ")")
    return "; ".join(parts) or "-"


def print_outcome(console: Console, s: MissionSummary, what: str = "mission") -> int:
    """The summary's verdict on the console; the exit status (0: it succeeded)."""
    reasons = s.reasons()
    if reasons:
        console.print(f"[bold red]{what} did not succeed:[/] " + "; ".join(reasons))
        return 1
    console.print(f"[bold green]{what} succeeded[/]")
    return 0


def summary_table(s: MissionSummary) -> Table:
    t = Table(title="Mission summary", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    for k, v in summary_rows(s):
        t.add_row(k, v)
    return t
