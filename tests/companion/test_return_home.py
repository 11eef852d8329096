"""A return flown home by the formation law (companion.landing, ``return_flight =
"formation"``), for real: one companion of vehicle 0 (home: the mission origin) flying a
slot 12 m east, 4 m up. Told to return (by a command, or by the ground-lost failsafe), it
flies to ``return_altitude_m`` over its launch point in offboard, keeping its distance
from a UAV heard on the way, and lands there: no RTL climb to the autopilot's return
altitude (the mock's, as PX4's, 60 m), no straight line through another UAV."""

from __future__ import annotations

import math
import threading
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

SLOT = (12.0, 0.0, 4.0)  # ENU about the target at the origin


def fly_to_slot(network: Network, fleet: MockFleet, companions: list[RunningCompanion],
                **sections: Any) -> tuple[Ground, RunningCompanion]:
    ground = network.ground()
    ground.set_plan(make_plan([SLOT], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network, **sections), network)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.ARMED, 5)
    assert ground.command(CommandKind.START_FORMATION, 0).result is AckResult.ACCEPTED
    assert fleet.wait_until(lambda f: math.dist(enu(f), SLOT) < 1.0, 20.0)
    return ground, c


def enu(fleet: MockFleet) -> tuple[float, float, float]:
    north, east, down = fleet.truth(0).position_ned
    return east, north, -down


@contextmanager
def watched(fleet: MockFleet) -> Iterator[list[tuple[float, float, float]]]:
    """Vehicle 0's true positions every 20 ms while the block runs."""
    seen: list[tuple[float, float, float]] = []
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(0.02):
            seen.append(enu(fleet))

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        yield seen
    finally:
        stop.set()
        t.join(2.0)


def landed_at_home(fleet: MockFleet, seen: list[tuple[float, float, float]]) -> None:
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LAND", 25.0)
    x, y, z = enu(fleet)
    assert math.hypot(x, y) < 0.7 and z < 6.0  # over its launch point, from 5 m
    assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] < 0.2, 15.0)
    assert max(p[2] for p in seen) < 10.0  # never the RTL's climb (to 60 m)


def test_a_commanded_return_flies_home_around_a_uav_and_lands_there(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground, c = fly_to_slot(network, fleet, companions)
    uav_7 = (6.0, 0.6, 4.5)  # hovering on the way home, a little aside of the straight line
    with picture_of(ground.transport, 7, [uav_7]):
        wait_for(lambda: 7 in c.daemon._neighbours, 5.0)
        with watched(fleet) as seen:
            back = ground.command(CommandKind.RETURN, 0)
            assert back.result is AckResult.ACCEPTED
            assert fleet.truth(0).mode_name == "OFFBOARD"  # its own flight, not the RTL
            landed_at_home(fleet, seen)
        closest = min(math.dist(p, uav_7) for p in seen)
        d_sep = c.settings.control.apf_d0_m
        assert closest >= 0.75 * d_sep, closest  # kept its distance (the law's, not exact)
    assert c.daemon.counters["home_flights"] == 1
    assert c.daemon._plan is not None and c.daemon._plan.plan_id.endswith("-home-0")
    wait_for(lambda: c.daemon.lifecycle.phase in (Phase.LANDED, Phase.READY), 10.0)


def test_the_ground_lost_return_flies_home_the_same_way(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground, c = fly_to_slot(network, fleet, companions, failsafe={
        "ground_keep_station_s": 1.0, "ground_hold_s": 1.0, "ground_final_action": "return",
        "target_extrapolate_s": 30.0})
    with watched(fleet) as seen:
        ground.close()
        ground.transport.close()
        wait_for(lambda: c.daemon.counters["home_flights"] == 1, 10.0)
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "OFFBOARD", 3.0)
        landed_at_home(fleet, seen)
    assert c.daemon.counters["home_flights"] == 1  # flown once, though the failsafe asks on


def test_a_start_after_a_held_return_flies_the_ground_plan_again(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    """The operator holds the return and resumes: the start means the ground's plan (the
    one the operator sees), not the UAV's own way home."""
    fleet = fleets(1)
    ground, c = fly_to_slot(network, fleet, companions)
    assert ground.command(CommandKind.RETURN, 0).result is AckResult.ACCEPTED
    wait_for(lambda: math.dist(enu(fleet), SLOT) > 3.0, 10.0)  # on its way home
    assert ground.command(CommandKind.HOLD, 0).result is AckResult.ACCEPTED
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", 3.0)
    resumed = ground.command(CommandKind.START_FORMATION, 0, plan_id="p1")
    assert resumed.result is AckResult.ACCEPTED, resumed
    assert c.daemon._plan is not None and c.daemon._plan.plan_id == "p1"
    assert fleet.wait_until(lambda f: math.dist(enu(f), SLOT) < 1.0, 20.0)  # its slot again
    assert fleet.truth(0).mode_name == "OFFBOARD"


def test_a_return_home_onto_a_landed_uav_lands_from_a_clear_column_near_it(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    """Home, its land is held by a UAV landed within ``land_column_m`` of its launch point:
    with the ground there, as without it, it lands from a clear column of its own nearby,
    not hold there until the ground's return timeout fails the mission."""
    fleet = fleets(1)
    ground, c = fly_to_slot(network, fleet, companions)
    uav_7 = (1.2, 0.0, 0.0)  # landed 1.2 m from vehicle 0's launch point (the origin)
    with picture_of(ground.transport, 7, [uav_7]):
        wait_for(lambda: 7 in c.daemon._neighbours, 5.0)
        assert ground.command(CommandKind.RETURN, 0).result is AckResult.ACCEPTED
        wait_for(lambda: c.daemon.counters["land_column_blocked"] >= 1, 25.0)  # home, held
        wait_for(lambda: c.daemon.counters["column_relocations"] == 1, 10.0)
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LAND", 20.0)
        assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] < 0.2, 15.0)
        x, y, _ = enu(fleet)
        f = c.settings.failsafe
        assert math.hypot(x - uav_7[0], y - uav_7[1]) >= f.land_column_m  # clear of it
        assert math.hypot(x, y) < f.column_clearance_m + 2.0  # by its home, not far away
    wait_for(lambda: c.daemon.lifecycle.phase in (Phase.LANDED, Phase.READY), 10.0)
