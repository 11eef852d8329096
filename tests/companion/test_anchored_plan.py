"""An anchored plan (the landing formation, gcs.landing) is flown about its own fixed point,
without a target estimate, for real: a companion that has no estimate refuses the
formation, and flies the anchored plan to its slot and stays in it, with no target-lost
failsafe. So a swarm that lost the target can still spread before it lands."""

from __future__ import annotations

import math
import time

from companion.failsafe import Failsafe
from companion.lifecycle import Phase
from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
)
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for

ANCHOR = (2.0, 3.0, 0.0)  # ENU, m
OFFSET = (4.0, 0.0, 4.0)


def test_an_anchored_plan_is_flown_without_a_target_estimate(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground = network.ground()
    ground.set_plan(make_plan([OFFSET], [0]))  # no target estimate is ever fed
    c = RunningCompanion(companion_settings(0, fleet.base_port, network), network)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.TAKEOFF, 0, altitude_m=3.0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 15.0)
    refused = ground.command(CommandKind.START_FORMATION, 0)
    assert refused.result is AckResult.REFUSED and refused.reason == "no fresh target estimate"

    anchored = make_plan([OFFSET], [0], plan_id="p1-land").model_copy(
        update={"anchored": True, "target": ANCHOR, "variant": "landing"})
    ground.set_plan(anchored)
    wait_for(lambda: c.daemon._plan is not None and c.daemon._plan.plan_id == "p1-land", 3.0)
    assert ground.command(CommandKind.START_FORMATION, 0).result is AckResult.ACCEPTED

    slot = tuple(a + o for a, o in zip(ANCHOR, OFFSET, strict=True))

    def enu() -> tuple[float, float, float]:
        n, e, d = fleet.truth(0).position_ned  # its home is the mission's origin
        return e, n, -d

    # to its slot, and held there for 1 s, in formation all along, with no estimate
    deadline, inside_since = time.monotonic() + 25.0, None
    while time.monotonic() < deadline:
        assert c.daemon.lifecycle.phase is Phase.IN_FORMATION
        assert Failsafe.TARGET_LOST not in c.daemon._active
        now = time.monotonic()
        if math.dist(enu(), slot) >= 0.3:
            inside_since = None
        elif inside_since is None:
            inside_since = now
        elif now - inside_since >= 1.0:
            break
        time.sleep(0.02)
    else:
        raise AssertionError(f"not held at its slot {slot}: {enu()}")
