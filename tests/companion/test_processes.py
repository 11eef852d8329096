"""End to end with real processes: ``infoswarm companion`` daemons against mock vehicles.

A neighbour's process is killed (SIGKILL): the follower leaves it out and flies to its own
slot about the target. A SIGTERM hands the vehicle to Hold, closes the link and the
session, and the process exits 0.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from companion.frames import GeodeticOrigin, geodetic_to_enu
from companion.testing import ORIGIN, FleetFactory, Network, make_plan, settle, still
from protocol.messages import AckResult, CommandKind, Failsafe, Lifecycle
from protocol.testing import wait_for
from sim_bridge.mock import MockFleet

pytestmark = pytest.mark.slow
FRAME = GeodeticOrigin(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)


@pytest.fixture
def fleet2(fleets: FleetFactory) -> MockFleet:
    return fleets(2)


def config(path: Path, network: Network) -> Path:
    """The ``[companion]`` table both daemons share (TOML written as JSON-compatible text)."""
    zenoh = network.client_settings
    text = "\n".join([
        "[companion]", 'mission = "ctest"',
        "[companion.zenoh]", 'mode = "client"', f"connect = {json.dumps(list(zenoh.connect))}",
        "[companion.origin]", f"lat_deg = {ORIGIN.lat_deg}", f"lon_deg = {ORIGIN.lon_deg}",
        f"alt_m = {ORIGIN.alt_m}",
    ])
    path.write_text(text + "\n")
    return path


def spawn(cfg: Path, uav: int, port: int) -> subprocess.Popen[bytes]:
    """The daemon of UAV ``uav``; its output goes to ``uav<N>.log`` beside the config."""
    with (cfg.parent / f"uav{uav}.log").open("wb") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "infoswarm.cli", "--log-level", "INFO", "companion",
             "--config", str(cfg), "--uav-id", str(uav), "--sensor", "camera",
             "--mavlink", f"udpin:127.0.0.1:{port}"],
            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )


@pytest.fixture
def processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    try:
        yield started
    finally:
        for p in started:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)


def test_killed_neighbour_and_sigterm(
    network: Network, fleet2: MockFleet, processes: list[subprocess.Popen[bytes]],
    tmp_path: Path,
) -> None:
    ground = network.ground()
    target, offsets = (2.0, 2.0, 0.0), [(0.0, -3.0, 3.0), (3.0, 0.0, 4.0)]
    ground.set_plan(make_plan(offsets, [0, 1]))
    ground.feed_target(still(target))
    cfg = config(tmp_path / "companion.toml", network)
    processes += [spawn(cfg, uav, fleet2.base_port + uav) for uav in (0, 1)]
    for uav in (0, 1):
        wait_for(lambda u=uav: (s := ground.status(u)) is not None
                 and s.lifecycle is Lifecycle.READY, 20.0)
        assert ground.command(CommandKind.ARM, uav).result is AckResult.ACCEPTED
    for uav in (0, 1):
        wait_for(lambda u=uav: (s := ground.status(u)) is not None
                 and s.lifecycle is Lifecycle.ARMED, 5.0)
        assert ground.command(CommandKind.START_FORMATION, uav).result is AckResult.ACCEPTED
    processes[0].kill()  # the leader's computer dies
    processes[0].wait(timeout=5)
    wait_for(lambda: (s := ground.status(1)) is not None
             and s.failsafe is Failsafe.NEIGHBOUR_STALE, 5.0)

    def follower_error() -> float:
        t = fleet2.truth(1)
        p = geodetic_to_enu(t.lat, t.lon, t.alt, FRAME)
        return float(np.linalg.norm(p - np.add(target, offsets[1])))

    settle(follower_error, 0.3, 1.0, 20.0)  # alone: to its own slot about the target
    assert fleet2.truth(1).mode_name == "OFFBOARD"
    processes[1].send_signal(signal.SIGTERM)
    assert processes[1].wait(timeout=10) == 0
    assert fleet2.truth(1).mode_name == "AUTO.LOITER"  # held before it let go
    out = (tmp_path / "uav1.log").read_text()
    assert "companion of UAV 1 stopped" in out
    assert "hold accepted (companion stopping)" in out
