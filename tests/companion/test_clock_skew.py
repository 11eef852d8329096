"""Clocks that disagree (issue 12): a companion computer whose wall clock is 2 s ahead of
the ground's flies the formation all the same, over real Zenoh (through a router) and real
UDP MAVLink; its skew is measured and reported. Without mission time (the router's clock)
every message between the two was dropped: the ground's as stale at the companion, the
companion's as from the future at the ground."""

from __future__ import annotations

import time

import numpy as np

from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    settle,
    still,
)
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for

from .test_flight import enu

SKEW_S = 2.0


def ahead() -> float:
    return time.time() + SKEW_S


def test_a_companion_2_s_ahead_flies_its_slot_and_reports_its_skew(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground = network.ground()
    target, offset = (1.0, 1.0, 0.0), (2.0, 0.0, 4.0)
    ground.set_plan(make_plan([offset], [0]))
    ground.feed_target(still(target))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network), network, ahead)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 15)
    assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.ARMED, 5)
    ack = ground.command(CommandKind.START_FORMATION, 0, timeout=10.0, plan_id="p1")
    assert ack.result is AckResult.ACCEPTED, ack
    slot = np.add(target, offset)
    settle(lambda: float(np.linalg.norm(enu(fleet, 0) - slot)), 0.3, 1.0, 30.0)
    status = ground.status(0)
    assert status is not None and status.failsafe.value == "none"
    assert status.clock_offset_s is not None and abs(status.clock_offset_s - SKEW_S) < 0.05
    dropped = {k: n for k, n in status.counters.items()
               if k.endswith((".stale", ".future"))}
    assert dropped == {}, dropped
