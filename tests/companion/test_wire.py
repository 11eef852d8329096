"""The companion's Zenoh side against a ground service on a real loopback network."""

from __future__ import annotations

from companion.testing import Network, make_plan, still
from companion.wire import MissionWire
from protocol.keys import uav_sender
from protocol.messages import CommandKind, UavState
from protocol.testing import wait_for


def test_plan_target_commands_and_liveliness_arrive(network: Network) -> None:
    ground = network.ground()
    plan = make_plan([(3.0, 0.0, 4.0)], [7])
    ground.set_plan(plan)  # before the companion exists: it must ask the queryable
    wire = MissionWire(network.client(uav_sender(7)), 7)
    try:
        assert wait_for(lambda: wire.plan.get(), 5.0)
        got = wire.plan.get()
        assert got is not None and got.body.plan == plan
        wait_for(lambda: wire.ground_alive, 5.0)
        ground.feed_target(still((1.0, 2.0, 0.0)))
        target = wait_for(lambda: wire.target.get(), 5.0)
        assert target.body.position == (1.0, 2.0, 0.0)
        first = ground.send(CommandKind.HOLD, 7)
        wait_for(lambda: len(wire.commands) >= 1, 5.0)
        ground.send(CommandKind.LAND, None)  # cmd/all
        wait_for(lambda: len(wire.commands) >= 2, 5.0)
        cmds = [r.body for r in wire.commands.drain()]
        assert cmds[0].command_id == first
        assert {c.kind for c in cmds} == {CommandKind.HOLD, CommandKind.LAND}
        wire.publish_state(UavState(uav_id=7, position=(1, 2, 3), velocity=(0, 0, 0), yaw=0.0,
                                    stamp=target.received_at))
        seen = wait_for(lambda: ground.states.get("7"), 5.0)
        assert seen.body.position == (1.0, 2.0, 3.0)
        ground.token.close()
        wait_for(lambda: not wire.ground_alive, 5.0)
    finally:
        wire.close()

