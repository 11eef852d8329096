"""The pymavlink link against the mock vehicle over real UDP."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest

from companion.frames import GeodeticOrigin, geodetic_to_enu, ned_to_enu
from companion.link.base import CommandOutcome, FlightMode, LandedState
from companion.link.mavlink import RECENT_FIXES, TYPE_MASK_VELOCITY_YAW, MavlinkLink
from companion.settings import Flavour, MavlinkSettings
from companion.testing import FleetFactory
from protocol.testing import wait_for
from sim_bridge.mock import Flavour as MockFlavour
from sim_bridge.mock import MockFleet, MockSettings


@pytest.fixture
def fleet_link(fleets: FleetFactory) -> Iterator[tuple[MockFleet, MavlinkLink]]:
    fleet = fleets(1)
    url = f"udpin:127.0.0.1:{fleet.base_port}"
    link = MavlinkLink(MavlinkSettings(url=url, command_timeout_s=0.3))
    try:
        link.connect()
        assert link.wait_for_heartbeat(5.0)
        yield fleet, link
    finally:
        link.close()


def test_type_mask_is_velocity_and_yaw() -> None:
    # ignored: x y z (1 2 4), ax ay az (64 128 256), yaw rate (2048); used: vx vy vz, yaw
    assert TYPE_MASK_VELOCITY_YAW == 1 + 2 + 4 + 64 + 128 + 256 + 2048


def test_telemetry_matches_the_vehicle(fleet_link: tuple[MockFleet, MavlinkLink]) -> None:
    fleet, link = fleet_link
    assert link.wait_for_position(-1.0, 5.0)
    tel = wait_for(lambda: (t := link.telemetry()).landed is not LandedState.UNDEFINED and t, 5)
    truth = fleet.truth(0)
    assert tel.system_id == truth.sysid
    assert tel.mode is FlightMode.HOLD and not tel.armed  # PX4 idles in Hold
    assert tel.landed is LandedState.ON_GROUND
    home = truth.home
    origin = GeodeticOrigin(home.lat, home.lon, home.alt)
    assert tel.fix is not None
    p = geodetic_to_enu(tel.fix.lat_deg, tel.fix.lon_deg, tel.fix.alt_m, origin)
    np.testing.assert_allclose(p, 0.0, atol=0.02)  # degE7 and mm quantisation: ~1 cm
    # the snapshot keeps the last fixes, in the order they were taken, the newest last
    time.sleep(0.5)
    later = link.telemetry()
    recent = later.recent_fixes
    assert len(recent) == RECENT_FIXES and recent[-1] is later.fix
    taken = [f.taken_at for f in recent]
    assert taken == sorted(taken) and len(set(taken)) == len(taken)


def test_commands_fly_the_vehicle_in_offboard(fleet_link: tuple[MockFleet, MavlinkLink]) -> None:
    fleet, link = fleet_link
    assert link.arm().ok
    assert wait_for(lambda: link.telemetry().armed, 3.0)
    assert link.wait_for_position(-1.0, 5.0)
    result = link.takeoff(3.0)
    assert result.ok, result
    assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] > 2.8, timeout=10.0)
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", timeout=5.0)
    refused = link.set_mode(FlightMode.OFFBOARD)  # no setpoint stream yet: PX4 refuses
    assert refused.outcome is CommandOutcome.REJECTED
    # stream east at 1 m/s facing north (NED yaw 0), then enter offboard
    v_enu = np.array([1.0, 0.0, 0.0])
    for _ in range(10):
        link.send_velocity_ned(np.array([0.0, 1.0, 0.0]), 0.0)
        link.wait_for_position(link.telemetry().fix.received_at, 0.1)  # type: ignore[union-attr]
    assert link.set_mode(FlightMode.OFFBOARD).ok

    def flying_east() -> bool:
        link.send_velocity_ned(np.array([0.0, 1.0, 0.0]), 0.0)
        link.wait_for_position(link.telemetry().fix.received_at, 0.1)  # type: ignore[union-attr]
        fix = link.telemetry().fix
        assert fix is not None
        return bool(np.allclose(ned_to_enu(fix.velocity_ned), v_enu, atol=0.05))

    wait_for(flying_east, 5.0, poll_s=0.0)
    truth = fleet.truth(0)
    assert truth.mode_name == "OFFBOARD"
    assert abs(truth.yaw) < 0.05  # NED yaw 0: north
    assert link.telemetry().mode is FlightMode.OFFBOARD
    assert link.set_mode(FlightMode.HOLD).ok
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", timeout=2.0)


def test_non_finite_setpoint_never_leaves(fleet_link: tuple[MockFleet, MavlinkLink]) -> None:
    fleet, link = fleet_link
    before = fleet.link(0).counters().received.get("SET_POSITION_TARGET_LOCAL_NED", 0)
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="non-finite"):
            link.send_velocity_ned(np.array([0.0, bad, 0.0]), 0.0)
        with pytest.raises(ValueError, match="non-finite"):
            link.send_velocity_ned(np.zeros(3), bad)
    link.send_velocity_ned(np.zeros(3), 0.0)  # a good one, as a marker that the wire works
    wait_for(lambda: fleet.link(0).counters().received.get("SET_POSITION_TARGET_LOCAL_NED", 0)
             > before, 3.0)
    assert fleet.link(0).counters().received["SET_POSITION_TARGET_LOCAL_NED"] == before + 1


def test_cut_link_times_out_then_comes_back(fleet_link: tuple[MockFleet, MavlinkLink]) -> None:
    fleet, link = fleet_link
    fleet.link(0).cut(1.5)
    result = link.arm()
    assert result.outcome is CommandOutcome.TIMEOUT
    heard = link.telemetry().heard_at
    assert heard is not None
    # back: messages arrive again on the same socket, commands are answered again
    assert link.wait_for_position(heard, 5.0)
    assert link.arm().ok


def test_ardupilot_guided_takeoff_and_velocity(fleets: FleetFactory) -> None:
    fleet = fleets(1, settings=MockSettings(flavour=MockFlavour.ARDUPILOT))
    url = f"udpin:127.0.0.1:{fleet.base_port}"
    link = MavlinkLink(MavlinkSettings(url=url, flavour=Flavour.ARDUPILOT))
    try:
        link.connect()
        assert link.wait_for_heartbeat(5.0) and link.wait_for_position(-1.0, 5.0)
        assert link.telemetry().mode is FlightMode.MANUAL  # Copter boots in STABILIZE
        assert link.set_mode(FlightMode.TAKEOFF).ok  # GUIDED: Copter takes off inside it
        assert wait_for(lambda: link.telemetry().mode is FlightMode.OFFBOARD, 3.0)
        assert link.arm().ok
        assert link.takeoff(3.0).ok  # param7: metres above home
        assert fleet.wait_until(lambda f: -f.truth(0).position_ned[2] > 2.8, timeout=10.0)

        def flying_north() -> bool:
            link.send_velocity_ned((1.0, 0.0, 0.0), 0.0)
            link.wait_for_position(link.telemetry().fix.received_at, 0.1)  # type: ignore[union-attr]
            fix = link.telemetry().fix
            return fix is not None and abs(fix.velocity_ned[0] - 1.0) < 0.05

        wait_for(flying_north, 5.0, poll_s=0.0)
        assert fleet.truth(0).mode_name == "GUIDED"
        assert link.set_mode(FlightMode.HOLD).ok
        assert fleet.wait_until(lambda f: f.truth(0).mode_name == "LOITER", timeout=2.0)
    finally:
        link.close()
