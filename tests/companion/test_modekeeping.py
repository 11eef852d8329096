"""Mode requests that converge (issue 12): the rule on a virtual clock, then the companion
against a mock vehicle that demands a longer setpoint stream, over real UDP MAVLink and
real Zenoh. The oracle is the mock's own log of what it was asked and what it answered."""

from __future__ import annotations

import math
import time

import pytest

from companion.modekeeping import ModeKeepingSettings, OffboardAttempts
from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    still,
)
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet, MockSettings
from sim_bridge.mock.modes import Flavour
from sim_bridge.mock.settings import FlightSettings

# ---- the rule ---------------------------------------------------------------------------


def test_attempts_wait_for_longer_leads_and_back_off_then_stop_with_a_plain_reason() -> None:
    tries = OffboardAttempts(0.5, ModeKeepingSettings(lead_growth=2.0, backoff_s=1.0,
                                                      attempts=3))
    start = 100.0
    assert not tries.may_ask(start + 0.49, start)
    assert tries.may_ask(start + 0.5, start)
    assert tries.refused(start + 0.52, "TEMPORARILY_REJECTED") is None
    # lead 1.0 s reached, but backing off 1 s after the refusal
    assert not tries.may_ask(start + 1.4, start)
    assert tries.may_ask(start + 1.52, start)
    assert tries.refused(start + 1.53, "TEMPORARILY_REJECTED") is None
    assert tries.lead_s() == pytest.approx(2.0)
    assert not tries.may_ask(start + 3.5, start)  # backoff now 2 s: from 3.53
    assert tries.may_ask(start + 3.53, start)
    why = tries.refused(start + 3.55, "TEMPORARILY_REJECTED: setpoints streamed 3.5 s")
    assert why == ("the autopilot refused offboard 3 times: TEMPORARILY_REJECTED: setpoints "
                   "streamed 3.5 s")
    assert not tries.may_ask(start + 1000.0, start)  # it stops asking
    assert not OffboardAttempts(0.5, ModeKeepingSettings()).may_ask(math.inf, None)


# ---- against the mock vehicle -----------------------------------------------------------


def refusals(fleet: MockFleet, i: int) -> list[str]:
    with fleet.lock:
        return [e.detail for e in fleet.vehicles[i].events
                if e.what in ("offboard refused", "guided refused")]


def start_companion(network: Network, fleet: MockFleet, companions: list[RunningCompanion],
                    **sections: object) -> RunningCompanion:
    c = RunningCompanion(companion_settings(0, fleet.base_port, network, **sections), network)
    companions.append(c)
    return c


def lead_fleet(fleets: FleetFactory, lead_s: float, flavour: Flavour = Flavour.PX4
               ) -> MockFleet:
    return fleets(1, settings=MockSettings(
        flavour=flavour, flight=FlightSettings(offboard_entry_lead_s=lead_s)))


def test_px4_demanding_a_1_s_lead_grants_offboard_on_the_second_attempt(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = lead_fleet(fleets, 1.0)
    ground = network.ground()
    ground.set_plan(make_plan([(2.0, 0.0, 4.0)], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    start_companion(network, fleet, companions)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.ARMED, 5)
    ack = ground.command(CommandKind.START_FORMATION, 0, timeout=10.0, plan_id="p1")
    assert ack.result is AckResult.ACCEPTED, ack
    assert fleet.truth(0).mode_name == "OFFBOARD"
    refused = refusals(fleet, 0)
    assert len(refused) <= 1, refused  # entered on the second attempt at the latest
    assert all("1.00 s wanted first" in r for r in refused)


def test_a_vehicle_that_never_grants_is_asked_a_bounded_number_of_times_and_told_why(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = lead_fleet(fleets, 30.0)
    ground = network.ground()
    ground.set_plan(make_plan([(2.0, 0.0, 4.0)], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    start_companion(network, fleet, companions)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.TAKEOFF, 0, altitude_m=3.0).result is AckResult.ACCEPTED
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.HOLDING,
             30)
    ack = ground.command(CommandKind.START_FORMATION, 0, timeout=10.0, plan_id="p1")
    assert ack.result is AckResult.FAILED
    assert ack.reason.startswith("the autopilot refused offboard 3 times: ")
    assert "MAV_RESULT_TEMPORARILY_REJECTED" in ack.reason  # the autopilot's own result
    assert len(refusals(fleet, 0)) == 3
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.HOLDING
             and s.mode == "hold", 5)
    time.sleep(3.0)  # what must NOT happen: another request (the old loop asked every 2 s)
    assert len(refusals(fleet, 0)) == 3
    status = ground.status(0)
    assert status is not None and status.counters.get("offboard_given_up") == 1


def test_ardupilot_guided_is_kept_the_same_way(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = lead_fleet(fleets, 1.0, Flavour.ARDUPILOT)
    ground = network.ground()
    ground.set_plan(make_plan([(2.0, 0.0, 4.0)], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    start_companion(network, fleet, companions, mavlink={"flavour": "ardupilot"})
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)
    assert ground.command(CommandKind.TAKEOFF, 0, altitude_m=3.0).result is AckResult.ACCEPTED
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.HOLDING,
             30)
    assert fleet.truth(0).mode_name == "LOITER"
    ack = ground.command(CommandKind.START_FORMATION, 0, timeout=10.0, plan_id="p1")
    assert ack.result is AckResult.ACCEPTED, ack
    assert fleet.truth(0).mode_name == "GUIDED"
    assert 1 <= len(refusals(fleet, 0)) <= 1
