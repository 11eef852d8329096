"""Failures in flight, for real: a companion killed with SIGKILL, the ground service killed.

Each test flies a small mission on the whole stack (router, mock vehicles and companions as
processes) and checks what the operator would see: the vehicle of a dead companion holds by
itself (PX4's offboard-loss behaviour), the ground service reports the loss, the others keep
formation, and a restarted companion rejoins from the plan queryable; with the ground
service gone, the companions hold and then land on their own.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.demo import DemoSettings, DemoStack
from gcs.mission import Phase
from protocol.keys import SIM
from protocol.messages import Lifecycle, UavStatus
from protocol.receive import Received
from sim_bridge.simulator.scenario import ScenarioSettings
from sim_bridge.target_truth import MovingTarget, TruthPublisher

from .conftest import Mission

PX4_AUTO = 4
PX4_AUTO_LOITER = 3  # PX4 custom sub mode of Hold


def vehicle_mode(port: int, timeout: float = 10.0) -> tuple[int, int]:
    """(main mode, sub mode) of the mock vehicle that sends to ``port``, heard directly."""
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
    try:
        msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)
        assert msg is not None, "the vehicle sent no heartbeat"
        custom = int(msg.custom_mode)
        return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
    finally:
        link.close()


@pytest.mark.slow
@pytest.mark.timeout(420)
@pytest.mark.demo(uavs=4, duration_s=600.0,
                  companion_overrides=("failsafe.neighbour_stale_s=0.5",))
def test_killed_companion_is_planned_out_then_back_in(mission: Mission) -> None:
    """Issue 9's target: a companion killed while tracking is re-planned out within 3 s, the
    estimate is back within 1.5x of the smaller formation's prediction within 10 s; its
    vehicle holds by itself; restarted, it is planned back in and flies its new slot."""
    svc = mission.service
    mission.tick_until(lambda: svc.phase is Phase.TRACK, 200, "the formation reached")
    assert svc.plan is not None
    victim = next(s.uav_id for s in svc.plan.slots
                  if s.uav_id is not None and s.index != svc.plan.leader)
    assert victim is not None
    killed_at = time.time()
    mission.stack.kill(f"companion-{victim}", signal.SIGKILL)

    def planned_out() -> bool:
        return svc.plan is not None and svc.plan.slot_of_uav(victim) is None

    mission.tick_until(planned_out, 15, "re-planned without the killed UAV")
    replanned_after = time.time() - killed_at
    assert replanned_after <= 3.0 + 1.0 / svc.settings.loop_hz, replanned_after
    assert any(f"UAV {victim} lost" in e.reason for e in svc.machine.events)
    predicted = svc.plan.figures.predicted_sigma_m if svc.plan else None
    assert predicted is not None

    # within 10 s the estimate is back within 1.5x of what the smaller formation predicts
    t_back = time.monotonic() + 10.0
    while time.monotonic() < t_back:
        svc.tick()
        time.sleep(0.1)
    errors = []
    for _ in range(30):
        svc.tick()
        e = svc.snapshot().truth_error_m
        if e is not None:
            errors.append(e)
        time.sleep(0.1)
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    assert len(errors) >= 20 and rmse <= 1.5 * predicted, (rmse, predicted)

    # its vehicle holds by itself: PX4 falls back to Hold after the offboard loss timeout
    main, sub = vehicle_mode(mission.stack.mav_base + victim)
    assert (main, sub) == (PX4_AUTO, PX4_AUTO_LOITER)

    # restarted, it fetches the plan, is planned back in once steady, and flies its slot
    mission.stack.start_companion(victim)
    mission.tick_until(lambda: victim not in svc.machine.lost, 30, "the companion back")
    mission.tick_until(lambda: not planned_out(), 60, "re-planned with the UAV back")
    assert any(f"UAV {victim} back" in e.reason for e in svc.machine.events)
    mission.tick_until(lambda: mission.slot_errors().get(victim, 99.0) < 0.5, 90,
                       "the restarted UAV in its new slot")


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_killed_ground_service_companions_hold_then_land(tmp_path: Path) -> None:
    demo = DemoSettings(uavs=3, duration_s=600.0, companion_overrides=(
        "failsafe.ground_keep_station_s=2.0", "failsafe.ground_hold_s=3.0",
        'failsafe.ground_final_action="land"',
    ))
    with DemoStack(demo, tmp_path) as stack:
        stack.start_fleet()
        config = tmp_path / "mission.toml"
        config.write_text(
            "[gcs]\n"
            f'mission = "{demo.mission}"\n'
            "[gcs.zenoh]\n"
            f'mode = "client"\nconnect = ["{stack.router_endpoint}"]\nlease_ms = 3000\n'
            + (f'config_file = "{stack.fleet.zenoh_config("gcs")}"\n' if stack.fleet else "")
            + "[gcs.phases]\n"
            f"uavs_expected = {demo.uavs}\nuavs_min = {demo.uavs}\n"
            "track_duration_s = 600.0\n"
            "[gcs.target.cue]\n"
            f"position_enu_m = {list(demo.target_start)}\n"
        )
        gcs = stack.spawn("gcs", [sys.executable, "-m", "infoswarm.cli", "--log-level", "INFO",
                                  "launch", "--config", str(config), "--no-live",
                                  "--out", str(tmp_path / "gcs")])
        statuses: dict[int, UavStatus] = {}
        history: dict[int, list[tuple[Lifecycle, str]]] = {}
        lock = threading.Lock()

        def on_status(m: Received[UavStatus]) -> None:
            with lock:
                statuses[m.body.uav_id] = m.body
                seq = history.setdefault(m.body.uav_id, [])
                item = (m.body.lifecycle, m.body.failsafe.value)
                if not seq or seq[-1] != item:
                    seq.append(item)

        with stack.sim_transport() as sim, stack.open_transport(None) as ear:
            assert sim.sender == SIM
            truth = TruthPublisher(sim, MovingTarget(ScenarioSettings(),
                                                     np.asarray(demo.target_start)))
            truth.start()
            truth.release()
            sub = ear.subscribe(ear.keys.all_statuses, UavStatus, on_status)
            try:
                deadline = time.monotonic() + 200
                while True:
                    with lock:
                        flying = [s for s in statuses.values()
                                  if s.lifecycle is Lifecycle.IN_FORMATION]
                    if len(flying) >= 2:
                        break
                    assert gcs.alive(), (tmp_path / "logs" / "gcs.log").read_text()[-2000:]
                    assert time.monotonic() < deadline, "the formation never started"
                    time.sleep(0.2)
                in_air = {s.uav_id for s in flying}
                os.killpg(gcs.proc.pid, signal.SIGKILL)
                gcs.proc.wait(timeout=10)
                deadline = time.monotonic() + 60
                while True:
                    with lock:
                        down = {u for u in in_air if u in statuses
                                and statuses[u].lifecycle in (Lifecycle.LANDED, Lifecycle.READY)
                                and not statuses[u].armed}
                    if down == in_air:
                        break
                    assert time.monotonic() < deadline, f"not landed: {in_air - down}"
                    time.sleep(0.2)
            finally:
                sub.close()
                truth.close()
        for u in in_air:
            seen = history[u]
            assert any(f == "gcs_lost" for _, f in seen), seen
            lifecycles = [lc for lc, _ in seen]
            # kept station or held, then landed: never straight from the formation to ground
            assert Lifecycle.LANDING in lifecycles, seen
    codes = {n: c.proc.returncode for n, c in stack.children.items()}
    assert codes["gcs"] == -signal.SIGKILL
