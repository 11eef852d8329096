"""The demo's fleet split over two linked routers, secured, flies as one (issue 11, item 5).

Two ``infoswarm router`` processes (``router`` and ``router-1``, mutual TLS between them,
the fleet's ACL on each), two fleet hosts of three companions each (every companion with its
own identity and MAVLink key), one per router; the ground service and the mock vehicles on
router A. The mission must succeed, and what had to cross between the routers did: the
companions on router B fly the plan the ground put on router A, acknowledge its commands,
and take in their graph neighbours' states from router A at the control rate.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_hosts import companion_groups
from gcs.demo_run import run_demo
from gcs.missionlog import LogKind, read_log
from infoswarm.domain.plan import Plan
from protocol.messages import PlanMessage

CONTROL_HZ = 50.0


def _states_per_s(records: list, uav: int, since: float) -> float:  # type: ignore[type-arg]
    """UAV ``uav``'s direct neighbour states taken in per second, from ``since`` on."""
    seen = [(r.t, int(r.body.get("counters", {}).get("intake.states", 0))) for r in records
            if r.kind is LogKind.STATUS and int(r.body["uav_id"]) == uav and r.t >= since]
    assert len(seen) >= 2, f"no statuses of UAV {uav}"
    (t0, n0), (t1, n1) = seen[0], seen[-1]
    return (n1 - n0) / (t1 - t0)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_secured_demo_over_two_linked_routers_flies_as_one(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    demo = DemoSettings(uavs=6, routers=2, companions_per_process=3, duration_s=10.0)
    groups = companion_groups(demo.uavs, demo.companions_per_process, demo.routers)
    on_b = set(groups[1])  # DemoStack.router_of: group k on router k mod 2
    assert groups == [[0, 1, 2], [3, 4, 5]]
    with (tmp_path / "console.txt").open("w") as screen:
        result = run_demo(demo, out, live=False, console=Console(file=screen, width=160),
                          overrides=["plan.allocation.threshold=-1000.0"])  # all 6 fly
    said = " ".join((tmp_path / "console.txt").read_text().split())  # unwrapped
    assert result.ok, result.reasons
    assert "6 companions in 2 host processes of 3" in said
    assert "each with its own identity and MAVLink key" in said
    assert "over 2 linked Zenoh routers (router-to-router mutual TLS" in said
    records = list(read_log(out / "mission.jsonl"))
    plans = [PlanMessage.model_validate(r.body) for r in records if r.kind is LogKind.PLAN]
    assert plans
    plan: Plan = plans[-1].plan
    assert {s.uav_id for s in plan.slots} == set(range(6))
    # the companions on router B fly the plan the ground put on router A ...
    for uav in on_b:
        flown = {r.body.get("plan_id") for r in records
                 if r.kind is LogKind.STATUS and int(r.body["uav_id"]) == uav}
        assert plan.plan_id in flown, (uav, flown)
    # ... and acknowledged its commands (A to B, and back)
    acked = {int(r.body["uav_id"]) for r in records if r.kind is LogKind.ACK}
    assert on_b <= acked, acked
    # neighbour states across the link at the control rate: each UAV on B with graph
    # neighbours on A takes in more than it could from its neighbours on B alone (the
    # swarm picture, 10 Hz from the ground, is counted apart)
    formation = next(t for t, name, _ in result.summary.phases  # type: ignore[union-attr]
                     if name == "formation")
    crossing = 0
    for uav in sorted(on_b):
        slot = plan.slot_of_uav(uav)
        assert slot is not None
        neighbours = {plan.slots[j].uav_id for j in plan.neighbours(slot.index)}
        from_a = len(neighbours - on_b)
        if not from_a:
            continue
        crossing += 1
        rate = _states_per_s(records, uav, formation)
        same_router = CONTROL_HZ * (len(neighbours) - from_a)
        assert rate > same_router + 0.5 * CONTROL_HZ * from_a, (uav, neighbours, rate)
    assert crossing, f"no graph edge crosses the routers in {plan.edges}"
