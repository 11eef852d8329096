"""Mission commands against a companion and its mock vehicle: each acknowledged with its
result, refused with a reason when it cannot be done (the phase, the plan, the sensor),
run once when repeated."""

from __future__ import annotations

from companion.lifecycle import Phase
from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    still,
)
from infoswarm.domain.plan import Sensor
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for


def test_commands_take_off_return_and_abort(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground = network.ground()
    ground.set_plan(make_plan([(0.0, 0.0, 3.0)], [0], plan_id="p1"))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network), network)
    companions.append(c)
    wait_for(lambda: (s := ground.status(0)) is not None and s.lifecycle is Lifecycle.READY, 10)

    early = ground.command(CommandKind.START_FORMATION, 0)
    assert early.result is AckResult.REFUSED and "ready" in early.reason
    hold = ground.command(CommandKind.HOLD, 0)
    assert hold.result is AckResult.REFUSED and "not flying" in hold.reason

    arm = ground.command(CommandKind.ARM, 0)
    assert arm.result is AckResult.ACCEPTED
    arms = fleet.link(0).counters().received.get("COMMAND_LONG", 0)
    again = ground.send(CommandKind.ARM, 0, command_id=arm.command_id)  # a retry by the ground
    wait_for(lambda: c.daemon.counters["commands"] >= 4, 3.0)
    assert again == arm.command_id
    assert fleet.link(0).counters().received.get("COMMAND_LONG", 0) == arms  # not run twice

    takeoff = ground.command(CommandKind.TAKEOFF, 0, altitude_m=2.5)
    assert takeoff.result is AckResult.ACCEPTED
    assert c.daemon.lifecycle.phase is Phase.TAKING_OFF
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.HOLDING, 10.0)
    assert fleet.truth(0).mode_name == "AUTO.LOITER"
    assert abs(-fleet.truth(0).position_ned[2] - 2.5) < 0.5

    lidar = make_plan([(0.0, 0.0, 3.0)], [0], plan_id="p3")
    lidar = lidar.model_copy(update={"slots": (lidar.slots[0].model_copy(
        update={"sensor": Sensor.LIDAR}),)})
    ground.set_plan(lidar)
    wait_for(lambda: c.daemon._plan is not None and c.daemon._plan.plan_id == "p3", 3.0)
    sensor = ground.command(CommandKind.START_FORMATION, 0)
    assert sensor.result is AckResult.REFUSED and "lidar" in sensor.reason
    wrong = ground.command(CommandKind.START_FORMATION, 0, plan_id="p2")
    assert wrong.result is AckResult.REFUSED and "p3, not p2" in wrong.reason

    # over its launch point a return is what is left of it, the land (companion.landing):
    # no RTL climb to the autopilot's return altitude and back down
    rtl = ground.command(CommandKind.RETURN, 0)
    assert rtl.result is AckResult.ACCEPTED
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LAND", 2.0)
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.LANDING, 2.0)

    abort = ground.command(CommandKind.ABORT, 0)  # airborne: land where it is
    assert abort.result is AckResult.ACCEPTED
    assert fleet.truth(0).mode_name == "AUTO.LAND"
    # arm, takeoff, return, abort accepted; the repeated arm answered again, not counted
    wait_for(lambda: (s := ground.status(0)) is not None
             and s.counters.get("acks_accepted") == 4 and s.counters["acks_refused"] == 4, 3.0)
