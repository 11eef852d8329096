"""Companions fly mock vehicles over real UDP and real Zenoh: to the slot, after a moving
target, and in formation with each other. The oracle is the mock's truth (no GPS error)
in the mission frame; the tolerance 0.3 m is the issue's."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from companion.frames import GeodeticOrigin, geodetic_to_enu
from companion.testing import (
    ORIGIN,
    FleetFactory,
    Ground,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    moving,
    settle,
    still,
)
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet

FRAME = GeodeticOrigin(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
TOL_M = 0.3


@pytest.fixture
def fleet3(fleets: FleetFactory) -> MockFleet:
    return fleets(3)


def enu(fleet: MockFleet, i: int) -> npt.NDArray[np.float64]:
    """Vehicle ``i``'s true position in the mission frame."""
    t = fleet.truth(i)
    return np.array(geodetic_to_enu(t.lat, t.lon, t.alt, FRAME))


def start(network: Network, fleet: MockFleet, companions: list[RunningCompanion], uav: int
          ) -> RunningCompanion:
    """The companion of UAV ``uav`` on mock vehicle ``uav``."""
    c = RunningCompanion(companion_settings(uav, fleet.base_port + uav, network), network)
    companions.append(c)
    return c


def launch(ground: Ground, uav: int) -> None:
    """What the ground does: wait for the companion, arm, start the formation from the ground."""
    wait_for(lambda: (s := ground.status(uav)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.ARM, uav).result is AckResult.ACCEPTED
    wait_for(lambda: (s := ground.status(uav)) is not None and s.lifecycle is Lifecycle.ARMED, 5)
    ack = ground.command(CommandKind.START_FORMATION, uav, plan_id="p1")
    assert ack.result is AckResult.ACCEPTED, ack


def test_flies_from_the_ground_to_its_slot(
    network: Network, fleet3: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground = network.ground()
    target, offset = (4.0, -3.0, 0.0), (-3.0, 2.0, 4.0)
    ground.set_plan(make_plan([offset], [1]))
    ground.feed_target(still(target))
    start(network, fleet3, companions, uav=1)  # vehicle 1: its home is not the origin
    launch(ground, 1)
    slot = np.add(target, offset)
    settle(lambda: float(np.linalg.norm(enu(fleet3, 1) - slot)), TOL_M, 1.0, 20.0)
    truth = fleet3.truth(1)
    assert truth.mode_name == "OFFBOARD"
    # it faces the target: ENU yaw atan2(-r_y, -r_x), as NED yaw pi/2 - that
    want_ned = math.pi / 2 - math.atan2(-offset[1], -offset[0])
    assert abs(math.remainder(truth.yaw - want_ned, 2 * math.pi)) < 0.05
    status = wait_for(lambda: ground.status(1), 2)
    assert status.lifecycle is Lifecycle.IN_FORMATION and status.plan_id == "p1"
    assert status.counters["setpoints_sent"] > 0


def test_follows_a_moving_target(
    network: Network, fleet3: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground = network.ground()
    v, offset = (0.5, 0.3, 0.0), (2.0, 2.0, 3.0)  # the paper's target velocity
    ground.set_plan(make_plan([offset], [0]))
    ground.feed_target(moving((0.0, 0.0, 0.0), v))
    start(network, fleet3, companions, uav=0)
    launch(ground, 0)

    def error() -> float:
        return float(np.linalg.norm(enu(fleet3, 0) - np.add(ground.target_now(), offset)))

    # within 0.3 m of the moving slot for 3 s, while the slot moves 1.75 m: it follows
    held = settle(error, TOL_M, 3.0, 20.0)
    assert max(held) < TOL_M


def test_three_companions_hold_their_relative_offsets(
    network: Network, fleet3: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground = network.ground()
    offsets = [(0.0, -4.0, 3.0), (4.0, 0.0, 3.0), (-4.0, 0.0, 4.0)]
    ground.set_plan(make_plan(offsets, [0, 1, 2]))
    ground.feed_target(still((2.0, 2.0, 0.0)))
    for uav in range(3):
        start(network, fleet3, companions, uav)
    for uav in range(3):
        launch(ground, uav)
    o = np.array(offsets)

    def worst_pair_error() -> float:
        p = np.array([enu(fleet3, i) for i in range(3)])
        return max(float(np.linalg.norm((p[i] - p[j]) - (o[i] - o[j])))
                   for i in range(3) for j in range(i + 1, 3))

    settle(worst_pair_error, TOL_M, 1.0, 30.0)
    # each heard the others: the formation sum used fresh neighbours, none went stale
    for uav in range(3):
        status = wait_for(lambda u=uav: ground.status(u), 2)
        assert status.lifecycle is Lifecycle.IN_FORMATION
        assert status.failsafe.value == "none"
