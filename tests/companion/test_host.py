"""The fleet host: several whole companions in one process, each independent of the others
(its own link to its own vehicle, its own Zenoh session)."""

from __future__ import annotations

import threading

from companion.host import FleetHost
from companion.testing import FleetFactory, Network, companion_settings, make_plan, still
from gcs.demo_hosts import companion_groups, describe
from protocol.messages import AckResult, CommandKind, Lifecycle
from protocol.testing import wait_for


def test_companions_in_one_host_fly_independently(
    network: Network, fleets: FleetFactory
) -> None:
    fleet = fleets(3)
    ground = network.ground()
    ground.set_plan(make_plan([(0.0, 0.0, 4.0), (6.0, 0.0, 4.0), (12.0, 0.0, 4.0)], [0, 1, 2]))
    ground.feed_target(still((0.0, 0.0, 0.0)))
    settings = [companion_settings(i, fleet.base_port + i, network) for i in range(3)]
    bad = companion_settings(7, 1, network, mavlink={"url": "/dev/infoswarm-no-such-port"})
    host = FleetHost([*settings, bad], per_loop=2)  # two loops: UAVs 0 and 2, and 1
    stop = threading.Event()
    try:
        host.start(stop)
        assert set(host.failed) == {7}  # no such serial port: left out, the rest fly
        for i in range(3):
            wait_for(lambda i=i: (s := ground.status(i)) is not None
                     and s.lifecycle is Lifecycle.READY, 30.0)
        assert ground.command(CommandKind.ARM, 1).result is AckResult.ACCEPTED
        wait_for(lambda: (s := ground.status(1)) is not None
                 and s.lifecycle is Lifecycle.ARMED, 10.0)
        # the others did not hear UAV 1's command: each companion is its own
        for i in (0, 2):
            s = ground.status(i)
            assert s is not None and s.lifecycle is Lifecycle.READY and not s.armed
        assert fleet.truth(1).armed and not fleet.truth(0).armed
    finally:
        stop.set()
        host.join(timeout_s=15.0)
    assert len(host.threads) == 2 and not any(t.is_alive() for t in host.threads)
    assert not host.errors


def test_the_demo_chooses_hosts_by_size() -> None:
    assert companion_groups(6, None) == [[i] for i in range(6)]
    groups = companion_groups(48, None)
    assert len(groups) == 4 and sorted(i for g in groups for i in g) == list(range(48))
    assert [len(g) for g in companion_groups(13, None)] == [7, 6]
    assert companion_groups(4, 2) == [[0, 1], [2, 3]]
    # split over routers: at least one process per router
    assert companion_groups(12, None, min_groups=2) == [list(range(6)), list(range(6, 12))]
    assert companion_groups(3, None, min_groups=4) == [[0], [1], [2]]
    assert "each with its own identity" in describe(companion_groups(12, None), secured=True)
    assert "one per UAV" in describe(companion_groups(6, None))
    assert "4 host processes of 12" in describe(groups)


def test_the_host_command_line_reads_each_companion() -> None:
    import argparse

    import pytest

    from companion.host_cli import _uav

    assert _uav("3:camera:udpin:127.0.0.1:14543") == (3, "camera", "udpin:127.0.0.1:14543", None)
    assert _uav("0:lidar:udpin:127.0.0.1:14540@15000") == (
        0, "lidar", "udpin:127.0.0.1:14540", 15000)
    for bad in ("x:camera:udpin:1:2", "1:radar:udpin:1:2", "1:camera", "1:camera:u@p"):
        with pytest.raises(argparse.ArgumentTypeError, match="ID:SENSOR:MAVLINK_URL"):
            _uav(bad)
