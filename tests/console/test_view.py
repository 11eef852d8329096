"""The console's frame: the plan's figures re-evaluated where the UAVs are, against the
planner's own figures; slots, errors, links and the estimate as the page draws them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs.console.view import ConsoleInput, TargetView, build_frame
from gcs.fleet import UavRecord
from gcs.mission import Event, Phase
from gcs.planning import PlanningResult, PlanSettings, plan_formation
from gcs.planning.comms import plan_sinr
from infoswarm.domain.plan import Plan
from protocol.messages import GeodeticOrigin, Lifecycle, UavState, UavStatus

TARGET = np.array([10.0, 20.0, 8.0])


@pytest.fixture(scope="module")
def planned() -> tuple[PlanSettings, PlanningResult]:
    s = PlanSettings(target_enu_m=tuple(TARGET))
    return s, plan_formation(s, created_unix=1000.0)


def assigned(plan: Plan) -> Plan:
    slots = tuple(sl.model_copy(update={"uav_id": 10 + sl.index}) for sl in plan.slots)
    return plan.model_copy(update={"slots": slots})


def frame_with(plan: Plan, s: PlanSettings, positions: dict[int, np.ndarray],
               cov: np.ndarray | None = None) -> dict:
    uavs = {}
    for uid, p in positions.items():
        st = UavState(uav_id=uid, position=tuple(p), velocity=(0.0, 0.0, 0.0), yaw=0.5,
                      stamp=1000.0)
        status = UavStatus(uav_id=uid, sensor=plan.slots[uid - 10].sensor,
                           lifecycle=Lifecycle.IN_FORMATION, mode="offboard", armed=True,
                           link_age_s=0.1)
        uavs[uid] = UavRecord(uid, alive=True, state=st, state_rx=1010.0 - (uid == 12),
                              status=status, status_rx=1000.0,
                              loop_hz=None if uid == 10 else 50.0 - uid / 7)
    inp = ConsoleInput(
        mode="live", mission="m", now=1010.0, started=1000.0, phase="track",
        origin=GeodeticOrigin(lat_deg=47.0, lon_deg=8.0, alt_m=400.0), plan=plan,
        plan_settings=s,
        target=TargetView(TARGET, np.zeros(3), np.diag([0.04, 0.09, 0.01]) if cov is None
                          else cov),
        truth=(10.1, 20.0, 8.0), uavs=uavs, online={u: True for u in uavs},
        events=(Event(1000.0, Phase.CONNECT, "mission started"),),
        notices=tuple(Event(1000.0 + k, Phase.TRACK, f"n{k}") for k in range(80)),
    )
    return build_frame(inp)


def test_at_the_slots_the_achieved_figures_are_the_planned_ones(planned) -> None:
    s, result = planned
    plan = assigned(result.plan)
    at_slots = {10 + sl.index: TARGET + np.asarray(sl.offset) for sl in plan.slots}
    f = frame_with(plan, s, at_slots)
    planned_f, now = f["plan"]["planned"], f["plan"]["achieved"]
    assert now["logdet_f"] == pytest.approx(plan.figures.logdet_f, abs=2e-3)
    assert now["gamma"] == pytest.approx(plan.figures.gamma, abs=2e-4)
    assert now["sinr_min_db"] == pytest.approx(plan.figures.sinr_min_db, abs=0.1)
    assert planned_f["logdet_f"] == pytest.approx(plan.figures.logdet_f, abs=1e-3)
    for u in f["uavs"]:
        assert u["err"] == pytest.approx(0.0, abs=0.01)
        assert u["slot_p"] == pytest.approx(list(at_slots[u["id"]]), abs=0.01)


def test_a_uav_off_its_slot_shows_its_error_and_costs_information(planned) -> None:
    s, result = planned
    plan = assigned(result.plan)
    pos = {10 + sl.index: TARGET + np.asarray(sl.offset) for sl in plan.slots}
    away = 10 + plan.slots[0].index
    pos[away] = TARGET + 3.0 * np.asarray(plan.slots[0].offset)  # three times as far out
    f = frame_with(plan, s, pos)
    err = next(u["err"] for u in f["uavs"] if u["id"] == away)
    assert err == pytest.approx(2.0 * np.linalg.norm(plan.slots[0].offset), abs=0.01)
    assert f["plan"]["achieved"]["logdet_f"] < plan.figures.logdet_f - 0.01


def test_links_are_the_plan_edges_and_each_uav_sinr_is_its_worst_incoming(planned) -> None:
    s, result = planned
    plan = assigned(result.plan)
    rng = np.random.default_rng(3)
    pos = {10 + sl.index: TARGET + np.asarray(sl.offset) + rng.normal(0, 1.5, 3)
           for sl in plan.slots}
    f = frame_with(plan, s, pos)
    assert sorted((a, b) for a, b, _ in f["links"]) == sorted(
        (10 + i, 10 + j) for i, j in plan.edges)
    m = len(plan.slots)
    adj = np.zeros((m, m), dtype=bool)
    for i, j in plan.edges:
        adj[i, j] = adj[j, i] = True
    ref = plan_sinr(np.array([pos[10 + k] for k in range(m)]), adj, s.comms).per_uav_db
    for u in f["uavs"]:
        assert u["sinr"] == pytest.approx(ref[u["id"] - 10], abs=0.06)
    for _, _, db in f["links"]:  # a link's colour is its worse direction: >= each end's min
        assert db is not None


def test_the_frame_is_strict_json_with_the_estimate_and_bounded_notices(planned) -> None:
    s, result = planned
    plan = assigned(result.plan)
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.0025]])
    f = frame_with(plan, s, {10: TARGET + 5.0}, cov=cov)
    text = json.dumps(f, allow_nan=False)
    back = json.loads(text)
    assert back["target"]["cov_xy"] == [[0.04, 0.01], [0.01, 0.09]]
    assert back["target"]["sigma_z"] == pytest.approx(0.05)
    assert back["plan"]["achieved"] is None  # slots without a known UAV: nothing to compare
    assert len(back["notices"]) == 50 and back["notices"][-1][2] == "n79"
    assert back["origin"] == {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 400.0}
    assert math.isclose(back["fov"]["camera"][0], s.sensors.camera.hfov_deg)


def test_each_uavs_loop_rate_goes_out_with_the_rate_told_as_slow(planned) -> None:
    s, result = planned
    plan = assigned(result.plan)
    positions = {10 + sl.index: TARGET + np.asarray(sl.offset) for sl in plan.slots}
    f = frame_with(plan, s, positions)
    loops = {u["id"]: u["loop"] for u in f["uavs"]}
    assert loops[10] is None  # not heard long enough
    assert loops[11] == pytest.approx(50.0 - 11 / 7, abs=0.05)
    assert loops[12] == 0.0  # no state for a second: its loop is not running, as seen here
    assert f["loop_told_hz"] == pytest.approx(45.0)
