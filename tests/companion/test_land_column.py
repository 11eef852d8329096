"""A companion does not land its vehicle onto a UAV it hears below it, nor climb into its
return with a UAV above it (companion.control.column), for real: a mock vehicle
holding 4 m up, UAV 7 in the ground's swarm picture 0.5 m across. It refuses the abort, the
land or the return, says why and holds; once UAV 7 is heard elsewhere, the command is flown."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from companion.lifecycle import Phase
from companion.testing import (
    FleetFactory,
    Ground,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    picture_of,
    still,
)
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet

Vec3 = tuple[float, float, float]


@contextmanager
def holding_near_uav_7(network: Network, fleet: MockFleet, companions: list[RunningCompanion],
                       where: list[Vec3], **sections: Any
                       ) -> Iterator[tuple[Ground, RunningCompanion]]:
    """UAV 0 holding 4 m over its home (the origin), UAV 7 in the picture at ``where[0]``
    (changed by the test) while the block runs."""
    ground = network.ground()
    ground.set_plan(make_plan([(8.0, 0.0, 4.0)], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network, **sections), network)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.TAKEOFF, 0, altitude_m=4.0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 15.0)
    with picture_of(ground.transport, 7, where):
        wait_for(lambda: 7 in c.daemon._neighbours, 5.0)
        yield ground, c


def moved_away(c: RunningCompanion, where: list[Vec3]) -> None:
    """UAV 7 heard at its own home, 5 m east: the column is clear."""
    where[0] = (5.0, 0.0, where[0][2])
    wait_for(lambda: abs(c.daemon._neighbours[7].position[0] - 5.0) < 1e-9, 3.0)


def test_a_companion_holds_instead_of_landing_onto_a_uav_below(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)

    def altitude() -> float:
        return -fleet.truth(0).position_ned[2]

    where: list[Vec3] = [(0.5, 0.0, 0.0)]  # UAV 7 on the ground, 0.5 m east of the column
    with holding_near_uav_7(network, fleet, companions, where) as (ground, c):
        abort = ground.command(CommandKind.ABORT, 0)
        assert abort.result is AckResult.REFUSED
        assert abort.reason == ("landing column blocked by UAV 7 0.5 m across and "
                                f"{altitude():.1f} m below: holding instead")
        land = ground.command(CommandKind.LAND, 0)  # asked again: the same answer
        assert land.result is AckResult.REFUSED and "UAV 7" in land.reason
        time.sleep(2.0)  # what must NOT happen: a descent
        assert fleet.truth(0).mode_name == "AUTO.LOITER"
        assert altitude() > 3.5
        assert c.daemon.lifecycle.phase is Phase.HOLDING
        wait_for(lambda: (s := ground.status(0)) is not None
                 and s.counters.get("land_column_blocked") == 2, 3.0)

        moved_away(c, where)
        assert ground.command(CommandKind.LAND, 0).result is AckResult.ACCEPTED
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LAND", 3.0)
        wait_for(lambda: altitude() < 3.0, 10.0)


def test_a_companion_holds_instead_of_climbing_into_a_uav_above(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    """The autopilot's return (``return_flight = "autopilot"``) climbs straight up first:
    UAV 7 hovering 2 m above, 0.5 m across, would be met (and a stacked pair ends at one
    altitude in one place)."""
    fleet = fleets(1)

    def altitude() -> float:
        return -fleet.truth(0).position_ned[2]

    where: list[Vec3] = [(0.5, 0.0, 6.0)]
    with holding_near_uav_7(network, fleet, companions, where,
                            failsafe={"return_flight": "autopilot"}) as (ground, c):
        back = ground.command(CommandKind.RETURN, 0)
        assert back.result is AckResult.REFUSED
        assert back.reason.startswith("return column blocked by UAV 7 0.5 m across and ")
        assert back.reason.endswith(" m above: holding instead")
        time.sleep(2.0)  # what must NOT happen: the climb
        assert fleet.truth(0).mode_name == "AUTO.LOITER"
        assert 3.5 < altitude() < 4.5
        assert c.daemon.counters["return_column_blocked"] == 1

        moved_away(c, where)
        assert ground.command(CommandKind.RETURN, 0).result is AckResult.ACCEPTED
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.RTL", 3.0)
