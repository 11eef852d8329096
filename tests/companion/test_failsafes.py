"""Each failsafe of the architecture page, triggered for real against a flying companion.

Target estimate lost (the ground stops publishing it), ground service gone (its session
closes), autopilot link lost (the mock's link is cut) and a pilot taking over (a second
MAVLink client changes the mode). The neighbour failsafe is in test_processes.py (a
neighbour's process is killed). Each test flies one companion of vehicle 0, whose home is
the mission origin, to a slot 3 m above the target at the origin.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import pytest
from pymavlink import mavutil

from companion.lifecycle import Phase
from companion.testing import (
    ORIGIN,
    FleetFactory,
    Ground,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    still,
)
from protocol.keys import uav_sender
from protocol.messages import AckResult, CommandKind, Failsafe, Lifecycle, PlanMessage, UavState
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet


@pytest.fixture
def fleet(fleets: FleetFactory) -> MockFleet:
    return fleets(1)


def fly(network: Network, fleet: MockFleet, companions: list[RunningCompanion],
        **sections: Any) -> tuple[Ground, RunningCompanion]:
    """A companion in formation, its vehicle in offboard (launched from the ground)."""
    ground = network.ground()
    ground.set_plan(make_plan([(0.0, 0.0, 3.0)], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network, **sections), network)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.ARMED, 5)
    assert ground.command(CommandKind.START_FORMATION, 0).result is AckResult.ACCEPTED
    assert fleet.truth(0).mode_name == "OFFBOARD"
    assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] > 1.0, 5.0)
    return ground, c


def mode(fleet: MockFleet) -> str:
    return fleet.truth(0).mode_name


def reasons(c: RunningCompanion) -> list[str]:
    return [t.reason for t in c.daemon.lifecycle.history]


def test_target_lost_extrapolates_then_holds(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground, c = fly(network, fleet, companions,
                    failsafe={"target_fresh_s": 0.3, "target_extrapolate_s": 1.0})
    ground.stop_target()
    stopped = time.monotonic()
    wait_for(lambda: c.daemon.failsafe() is Failsafe.TARGET_LOST, 2.0)
    assert mode(fleet) == "OFFBOARD"  # still flying the formation, on the extrapolation
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
    held_after = time.monotonic() - stopped
    assert 1.2 <= held_after <= 2.3, held_after  # fresh 0.3 s + extrapolation 1.0 s
    wait_for(lambda: (s := ground.status(0)) is not None
             and s.lifecycle is Lifecycle.HOLDING and s.failsafe is Failsafe.TARGET_LOST, 3.0)
    assert any("target estimate lost" in r for r in reasons(c))


def test_ground_gone_keeps_station_then_holds_then_lands(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground, c = fly(network, fleet, companions, failsafe={
        "ground_keep_station_s": 1.0, "ground_hold_s": 1.0, "ground_final_action": "land",
        "target_extrapolate_s": 30.0})
    other = network.client(uav_sender(5))  # another UAV: it hears the beacons
    beacons: list[float] = []
    other.subscribe(other.keys.all_beacons, UavState, lambda r: beacons.append(r.body.stamp))
    time.sleep(1.0)
    assert beacons == []  # the ground is there: its picture, no beacon
    ground.close()
    ground.transport.close()  # its liveliness token goes with its session
    wait_for(lambda: c.daemon.failsafe() is Failsafe.GCS_LOST, 3.0)
    noticed = time.monotonic()
    assert mode(fleet) == "OFFBOARD"  # keeping station: still streaming
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
    held = time.monotonic()
    assert 0.8 <= held - noticed <= 1.6, held - noticed  # keep station 1 s
    speed = sum(v * v for v in fleet.truth(0).velocity_ned) ** 0.5
    assert speed < 0.6, speed  # it had braked where it was (climbing at up to 3 m/s before)
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LAND", 3.0)
    assert 0.8 <= time.monotonic() - held <= 1.6  # hold 1 s
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.LANDING, 1.0)
    assert sum("ground service gone" in r for r in reasons(c)) == 2  # hold, then land
    # the ground gone, its picture with it: UAV 0's beacon at beacon_hz, landing too
    span = beacons[-1] - beacons[0]
    # about 10 Hz: rate-limited on the states' stamps (at most 10 a second), fewer only if a
    # loaded machine makes the loop skip states
    assert span > 1.5 and 0.5 * 10.0 * span <= len(beacons) - 1 <= 1.1 * 10.0 * span, (
        len(beacons), span)
    other.close()


@pytest.mark.parametrize(("action", "flown", "height"),
                         [("land", "AUTO.LAND", 0.0), ("return", "AUTO.RTL", 6.0)])
def test_ground_gone_does_not_land_or_return_into_a_uav_but_beside_it(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion], action: str,
    flown: str, height: float,
) -> None:
    """The ground-lost failsafe's land (or return) goes through the column check
    (companion.control.column): UAV 7, heard once in the picture 0.3 m across from this
    UAV's column, standing on the ground (hovering 3 m above it), keeps it in Hold, said
    once though the failsafe asks every tick.
    With no ground service to move it, the companion then flies to a clear column of its
    own (at least column_clearance_m across from UAV 7) and lands (returns) from there."""
    from gcs.picture import SwarmPicturePublisher
    from protocol.messages import UavState

    ground, c = fly(network, fleet, companions, failsafe={
        "ground_keep_station_s": 1.0, "ground_hold_s": 1.0, "ground_final_action": action,
        "target_extrapolate_s": 30.0, "column_clearance_m": 4.0,
        "return_flight": "autopilot"})  # the return is the RTL, its climb checked
    assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] > 2.5, 10.0)
    picture = SwarmPicturePublisher(ground.transport, rate_hz=10.0)
    below = (0.3, 0.0)  # UAV 7 across, ENU (east, north) of the origin, vehicle 0's home

    def publish() -> None:
        picture.note(UavState(uav_id=7, position=(*below, height), velocity=(0.0, 0.0, 0.0),
                              yaw=0.0, stamp=time.time()))
        picture.publish_due(time.time())

    def across() -> float:
        north, east, _ = fleet.truth(0).position_ned
        return math.hypot(east - below[0], north - below[1])

    wait_for(lambda: 7 in c.daemon._neighbours, 5.0, every=publish)
    picture.close()
    ground.close()
    ground.transport.close()
    wait_for(lambda: c.daemon.failsafe() is Failsafe.GCS_LOST, 3.0)
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
    assert across() < 2.0  # held over UAV 7
    wait_for(lambda: c.daemon.counters["column_relocations"] == 1, 5.0)
    assert c.daemon.counters[f"{action}_column_blocked"] == 1  # said once
    assert fleet.wait_until(lambda f: mode(f) == "OFFBOARD", 3.0)
    assert fleet.wait_until(lambda f: mode(f) == flown, 10.0)
    from_there = across()
    assert from_there >= 4.0 - 0.5, from_there  # within the arrival tolerance of the column
    if action == "land":
        assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] < 0.2, 15.0)
        assert across() >= 3.5
    assert c.daemon.counters["column_relocations"] == 1


def test_link_cut_stops_reports_then_holds_when_back(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground, c = fly(network, fleet, companions)
    fleet.link(0).cut(3.0)
    wait_for(lambda: (s := ground.status(0)) is not None and s.failsafe is Failsafe.LINK_LOST
             and s.lifecycle is Lifecycle.FAILSAFE, 4.0)
    refused = ground.command(CommandKind.START_FORMATION, 0)
    assert refused.result is AckResult.REFUSED and "link" in refused.reason
    sent = c.daemon.counters["setpoints_sent"]
    time.sleep(0.3)
    assert c.daemon.counters["setpoints_sent"] == sent  # stopped: nothing into the void
    # back: the operator's rule (default: hold) puts it in Hold
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.HOLDING
             and s.failsafe is Failsafe.NONE, 6.0)
    assert mode(fleet) == "AUTO.LOITER"
    status = ground.status(0)
    assert status is not None and status.counters["link_losses"] == 1


def test_pilot_takeover_is_never_fought(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground, c = fly(network, fleet, companions)
    host, port = fleet.address(0)
    pilot: Any = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=240)
    try:
        pilot.mav.command_long_send(1, 1, 176, 0, 1, 4, 5, 0, 0, 0, 0)  # DO_SET_MODE AUTO.RTL
        assert fleet.wait_until(lambda f: mode(f) == "AUTO.RTL", 3.0)
        wait_for(lambda: (s := ground.status(0)) is not None
                 and s.failsafe is Failsafe.PILOT_OVERRIDE, 3.0)
        received = fleet.link(0).counters().received
        setpoints, commands = (received.get("SET_POSITION_TARGET_LOCAL_NED", 0),
                               received.get("COMMAND_LONG", 0))
        refused = ground.command(CommandKind.START_FORMATION, 0)
        assert refused.result is AckResult.REFUSED and "pilot" in refused.reason
        time.sleep(1.5)
        after = fleet.link(0).counters().received
        assert after.get("SET_POSITION_TARGET_LOCAL_NED", 0) <= setpoints + 1  # one in flight
        assert after.get("COMMAND_LONG", 0) == commands  # no mode asked back
        assert mode(fleet) == "AUTO.RTL"
        # the hand-back: the pilot selects Hold, the operator takes the vehicle with hold
        pilot.mav.command_long_send(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)  # AUTO.LOITER
        assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
        wait_for(lambda: c.daemon._mode.value == "hold", 3.0)
        assert ground.command(CommandKind.HOLD, 0).result is AckResult.ACCEPTED
        assert c.daemon.lifecycle.phase is Phase.HOLDING
        assert c.daemon.failsafe() is Failsafe.NONE
    finally:
        pilot.close()


def test_origin_changed_in_flight_holds(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    ground, c = fly(network, fleet, companions)
    moved = ORIGIN.model_copy(update={"lat_deg": ORIGIN.lat_deg + 1e-4})  # 11 m north
    ground.plans.set(PlanMessage(plan=make_plan([(0.0, 0.0, 3.0)], [0]), origin=moved))
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 2.0)
    assert any("origin changed" in r for r in reasons(c))


def test_own_position_stale_brakes_and_holds(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    _, c = fly(network, fleet, companions)
    host, port = fleet.address(0)
    other: Any = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=240)
    try:  # someone turns GLOBAL_POSITION_INT off: heartbeats go on, positions stop
        other.mav.command_long_send(1, 1, 511, 0, 33, -1, 0, 0, 0, 0, 0)
        assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 3.0)
        wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 2.0)
        assert any("own position stale" in r for r in reasons(c))
    finally:
        other.close()


def test_a_stalled_stream_is_the_autopilots_failsafe_not_a_pilot(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    # the companion's loop stalls 1.25 s (a loaded computer): the autopilot's own setpoint
    # timeout (1 s) takes it out of offboard into Hold. That is no pilot's hand: the
    # companion holds with it, and the ground can still land it.
    ground, c = fly(network, fleet, companions)
    real, stalled = c.daemon.step, threading.Event()

    def stalling() -> None:  # after its tick, as a starved process: the loop reads first
        real()
        if not stalled.is_set():
            stalled.set()
            time.sleep(1.25)  # past the 1 s timeout

    c.daemon.step = stalling  # type: ignore[method-assign]
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LOITER", 4.0)
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 3.0)
    assert c.daemon.failsafe() is Failsafe.NONE
    assert c.daemon.counters["offboard_losses"] == 1
    assert c.daemon.counters["pilot_takeovers"] == 0
    assert any("left offboard" in r and "stalled" in r for r in reasons(c))
    assert ground.command(CommandKind.LAND, 0).result is AckResult.ACCEPTED
    assert fleet.wait_until(lambda f: mode(f) == "AUTO.LAND", 3.0)
