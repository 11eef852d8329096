"""Running the demo: the stack up, the mission flown, everything written, a verdict."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console

from gcs.console.launch import live_console
from gcs.demo import DemoSettings, DemoStack
from gcs.demo_hosts import describe
from gcs.mission import Phase
from gcs.mission_figures import draw_slot_errors, draw_trajectories
from gcs.missionlog import MissionLog, read_log
from gcs.perception_summary import perception_verdict
from gcs.runner import close_out, run_mission, summary_table, write_summary_md
from gcs.service import GroundService
from gcs.settings import GroundSettings
from gcs.summary import MissionSummary, collect
from infoswarm.config import apply_overrides
from protocol.keys import GCS, OPERATOR
from protocol.transport import Transport
from sim_bridge.simulator.scenario import ScenarioSettings
from sim_bridge.target_truth import MovingTarget, TruthPublisher


@dataclass
class DemoResult:
    ok: bool
    reasons: list[str] = field(default_factory=list)
    summary: MissionSummary | None = None
    wall_s: float = 0.0
    gcs_cpu_s: float = 0.0  # the ground service's process during the mission
    child_cpu_s: dict[str, float] = field(default_factory=dict)
    mission_s: float = 0.0  # from the first phase change to the last


def ground_settings(demo: DemoSettings, stack: DemoStack, overrides: list[str]) -> GroundSettings:
    base = {
        "mission": demo.mission,
        "zenoh": {**stack.client_settings().model_dump(mode="json"), "lease_ms": 3000},
        "phases": {"uavs_expected": demo.uavs, "uavs_min": demo.uavs,
                   "track_duration_s": demo.duration_s},
        "plan": {"allocation": {"n_max": max(2, demo.uavs)}},  # at most what flies
        "target": target_settings(demo),
    }
    return GroundSettings.model_validate(apply_overrides(base, overrides))


def target_settings(demo: DemoSettings) -> dict[str, object]:
    """With the simulated sensors, the swarm tracks on its own detections, cued by an
    operator's designation; without them, on the simulator's truth plus noise (debug)."""
    if not demo.sensors:
        return {"source": "debug_truth", "seed": demo.seed}
    cue = [a + b for a, b in zip(demo.target_start, demo.cue_offset_m, strict=True)]
    return {"source": "detections", "cue": {"position_enu_m": cue}}


def release_phase(demo: DemoSettings) -> Phase:
    """When the simulated target starts to move. Tracking on its own sensors, the swarm forms
    about the designated point (where its sensors will find the target) and the target moves
    once the formation holds it; on the debug truth it moves from the formation phase on."""
    return Phase.TRACK if demo.sensors else Phase.FORMATION


def start_truth(demo: DemoSettings, sim_net: Transport,
                service: GroundService) -> TruthPublisher:
    """The simulated target's truth on ``sim_net``, released when ``service`` reaches
    :func:`release_phase` (close it after the mission)."""
    truth = TruthPublisher(sim_net, MovingTarget(
        ScenarioSettings(), np.asarray(demo.target_start), ramp_s=demo.target_ramp_s)).start()
    release = release_phase(demo)
    service.phase_listeners.append(lambda p: truth.release() if p is release else None)
    return truth


def verdict(s: MissionSummary, d_sep: float, tracking_bound_m: float | None = None) -> list[str]:
    """Why the demo did not succeed (empty: it did): the summary's reasons (the failure,
    a UAV that left the formation), then what the demo demands of the flight itself."""
    reasons = s.reasons()
    if s.time_to_converge_s is None:
        reasons.append(f"the formation was never within {s.tolerance_m} m of its slots")
    worst = s.worst_tracking_error_m
    if tracking_bound_m is not None and worst is not None and worst > tracking_bound_m:
        reasons.append(f"the worst slot error while tracking was {worst:.1f} m "
                       f"(bound {tracking_bound_m} m)")
    if s.min_separation_m is not None and s.min_separation_m < d_sep:
        reasons.append(f"two UAVs came {s.min_separation_m:.2f} m apart (d_sep {d_sep} m)")
    down = [u for u, ok in s.landed_disarmed.items() if not ok]
    if down:
        reasons.append(f"UAVs {down} were not seen landed and disarmed")
    if s.failsafes_seen:
        reasons.append(f"failsafes: {', '.join(s.failsafes_seen)}")
    reasons += perception_verdict(s.perception)
    return reasons


def write_plan_report(service: GroundService, out: Path) -> None:
    if service.planning is None:
        return
    from gcs.plan_report import write_report
    from gcs.planning.compare import compare_allocations

    settings, result = service.planning
    large = result.plan.size > settings.formation.large_swarm_uavs  # its baselines take minutes
    rows = [] if large else compare_allocations(settings, time.perf_counter)
    write_report(result, rows, out / "plan")


def run_demo(demo: DemoSettings, out: Path, overrides: list[str] | None = None,
             live: bool = True, console: Console | None = None,
             web: str | None = None) -> DemoResult:
    console = console or Console()
    wall0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    with DemoStack(demo, out) as stack:
        with console.status(f"starting a router, {demo.uavs} mock vehicles and "
                            f"{demo.uavs} companions"):
            stack.start_fleet()
        priority = stack.companion_priority()
        console.print(f"companions: {describe(stack.companion_groups, demo.secure)}"
                      + (f", over {demo.routers} linked Zenoh routers" + (
                          " (router-to-router mutual TLS, the fleet's ACL on each)"
                          if demo.secure else "") if demo.routers > 1 else "")
                      + (f"; {priority}" if priority else ""))
        settings = ground_settings(demo, stack, overrides or [])
        (out / "ground_settings.json").write_text(settings.model_dump_json(indent=2))
        mlog = MissionLog(out / "mission.jsonl")
        gcs_net = stack.open_transport(GCS)
        sim_net = stack.sim_transport()
        service = GroundService(settings, gcs_net, mlog)
        truth = start_truth(demo, sim_net, service)
        cpu0 = time.process_time()
        try:
            service.start()
            with live_console(web, lambda: stack.open_transport(OPERATOR), console) as observe:
                run_mission(service, live=live and console.is_terminal,
                            timeout_s=demo.timeout_s, console=console,
                            observers=[observe] if observe else [])
        finally:
            gcs_cpu = time.process_time() - cpu0
            child_cpu = stack.cpu_seconds()
            service.close()
            truth.close()
            gcs_net.close()
            sim_net.close()
    summary = close_out(service, mlog, out)
    flight = collect(read_log(mlog.path))
    draw_trajectories(flight, out / "trajectories.png")
    draw_slot_errors(flight, out / "slot_errors.png", summary.tolerance_m)
    with console.status("writing the plan report"):
        write_plan_report(service, out)
    reasons = verdict(summary, settings.supervision.d_sep_m,
                      settings.supervision.tracking_error_bound_m)
    write_summary_md(summary, reasons, out, (
        ("trajectories", "trajectories.png"), ("slot error", "slot_errors.png"),
        ("coverage", "plan/coverage_rose.png")))
    result = DemoResult(ok=not reasons, reasons=reasons, summary=summary,
                        wall_s=time.monotonic() - wall0, gcs_cpu_s=gcs_cpu,
                        child_cpu_s=child_cpu,
                        mission_s=summary.phases[-1][0] - summary.phases[0][0]
                        if summary.phases else 0.0)
    (out / "demo.json").write_text(json.dumps({
        "ok": result.ok, "reasons": reasons, "wall_s": result.wall_s,
        "mission_s": result.mission_s, "gcs_cpu_s": result.gcs_cpu_s,
        "child_cpu_s": child_cpu, "uavs": demo.uavs,
    }, indent=2) + "\n")
    console.print(summary_table(summary))
    console.print(f"wrote {out}/: summary.md, mission.jsonl, trajectories.png, "
                  "slot_errors.png, plan/")
    if reasons:
        console.print("[bold red]demo failed:[/] " + "; ".join(reasons))
    else:
        console.print("[bold green]demo succeeded[/]")
    return result
