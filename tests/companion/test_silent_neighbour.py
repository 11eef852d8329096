"""A UAV that went silent is kept clear of, for real: a companion flying its mock vehicle
to its slot past the place where another UAV was last heard (once, in the ground's swarm
picture, before this companion started) keeps d_sep from it (companion.control.silent).
Before, the state left the separation keeping when it went stale, and the vehicle flew
through that place; and the picture left out a UAV unheard for 2 s, so a companion that
started later never learnt of it (gcs.picture)."""

from __future__ import annotations

import math
import threading
import time

from companion.lifecycle import Phase
from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    still,
)
from gcs.picture import SwarmPicturePublisher
from protocol.messages import AckResult, CommandKind, Lifecycle, UavState
from protocol.testing import wait_for

SILENT_AT = (4.0, 0.0, 2.0)  # ENU, m: on the straight way from home (the origin) to the slot
SLOT = (8.0, 0.0, 3.0)  # about the target at the origin


def test_a_companion_keeps_clear_of_where_a_silent_uav_was(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(1)
    ground = network.ground()
    ground.set_plan(make_plan([SLOT], [0]))
    ground.feed_target(still((0.0, 0.0, 0.0)))

    # UAV 7 was heard once, hovering there, 2.5 s before this companion starts, and never
    # again: the ground's picture still carries it, with its old stamp (gcs.picture)
    picture = SwarmPicturePublisher(ground.transport, rate_hz=10.0)
    picture.note(UavState(uav_id=7, position=SILENT_AT, velocity=(0.0, 0.0, 0.0), yaw=0.0,
                          stamp=time.time()))
    stop = threading.Event()

    def publish() -> None:
        while not stop.wait(0.05):
            picture.publish_due(time.time())

    feeder = threading.Thread(target=publish, daemon=True)
    feeder.start()
    try:
        time.sleep(2.5)
        c = RunningCompanion(companion_settings(0, fleet.base_port, network), network)
        companions.append(c)
        wait_for(lambda: (s := ground.status(0)) is not None
                 and s.lifecycle is Lifecycle.READY, 10)
        wait_for(lambda: 7 in c.daemon._neighbours, 5.0)
    finally:
        stop.set()
        feeder.join(2.0)
        picture.close()

    assert ground.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.ARMED, 5)
    assert ground.command(CommandKind.START_FORMATION, 0).result is AckResult.ACCEPTED

    def enu() -> tuple[float, float, float]:
        n, e, d = fleet.truth(0).position_ned  # its home is the mission's origin
        return e, n, -d

    closest, deadline, reached = math.inf, time.monotonic() + 25.0, False
    while time.monotonic() < deadline and not reached:
        p = enu()
        closest = min(closest, math.dist(p, SILENT_AT))
        reached = math.dist(p, SLOT) < 0.5
        time.sleep(0.01)
    assert reached, f"not at its slot: {enu()}"
    assert closest >= 2.0, closest  # d_sep
    assert c.daemon.counters["silent_obstacle_ticks"] > 0
