"""Clients nobody here wrote fly the mock: MAVSDK 4 (native library) and pymavlink.

Both do the companion's flight: connect, wait for a position, arm, take off, offboard
velocity 5 m north, check the telemetry says so (and the truth agrees), leave offboard,
land, disarm. Home points differ per vehicle, so the clients fly vehicle 1, not 0.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pymap3d
import pytest
from mock_client import Client, Streamer

from sim_bridge.mock import MockFleet, free_port_block
from sim_bridge.mock.enums import MavCmd, MavResult


def _wait(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.mark.slow
def test_mavsdk_flies_the_mock() -> None:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    base = free_port_block(2)
    with MockFleet.start(count=2, base_port=base) as fleet:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(f"udpin://127.0.0.1:{base + 1}")  # vehicle 1
            system = sdk.first_autopilot(10.0)
            assert system is not None
            tel, action, offboard = Telemetry(system), Action(system), Offboard(system)

            def ready() -> bool:
                h = tel.health()
                return bool(h.is_global_position_ok and h.is_home_position_ok and h.is_armable)

            _wait(ready, 10.0, "MAVSDK health (position, home, armable)")
            home = tel.home()
            assert home.latitude_deg == pytest.approx(fleet.homes[1].lat, abs=1e-7)
            assert Param(system).get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)

            action.arm()
            action.takeoff()  # PX4's default takeoff altitude
            _wait(lambda: tel.in_air() and tel.flight_mode() == FlightMode.HOLD, 10, "hold")
            start = tel.position_velocity_ned().position

            offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            offboard.start()
            offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            _wait(
                lambda: tel.position_velocity_ned().position.north_m - start.north_m >= 5.0,
                15,
                "5 m north",
            )
            offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            assert tel.flight_mode() == FlightMode.OFFBOARD
            moved = tel.position_velocity_ned().position
            truth = fleet.truth(1)
            assert truth.mode_name == "OFFBOARD"
            assert moved.north_m == pytest.approx(truth.position_ned[0], abs=0.15)
            assert abs(moved.east_m - start.east_m) < 0.05
            # the geodetic position says the same, in the shared frame
            pos = tel.position()
            n, e, _ = pymap3d.geodetic2ned(
                pos.latitude_deg,
                pos.longitude_deg,
                pos.absolute_altitude_m,
                home.latitude_deg,
                home.longitude_deg,
                home.absolute_altitude_m,
            )
            assert n == pytest.approx(truth.position_ned[0], abs=0.15)
            assert e == pytest.approx(truth.position_ned[1], abs=0.05)

            offboard.stop()  # MAVSDK switches to Hold
            _wait(lambda: fleet.truth(1).mode_name == "AUTO.LOITER", 5, "hold after offboard")
            action.land()
            _wait(lambda: not tel.in_air(), 20, "landed")
            action.disarm()
            _wait(lambda: not fleet.truth(1).armed, 5, "disarmed")
            assert not fleet.truth(0).armed  # vehicle 0 was never touched
            assert fleet.link(1).counters().dropped == {}
        finally:
            sdk.destroy()


@pytest.mark.slow
def test_pymavlink_flies_the_mock() -> None:
    base = free_port_block(2)
    with (
        MockFleet.start(count=2, base_port=base, speed=2.0) as fleet,
        Client(base + 1, target_system=2) as c,
    ):
        hb = c.wait("HEARTBEAT")
        assert c.conn.target_system == 2 and hb.autopilot == 12
        home = c.wait("HOME_POSITION")
        assert home.latitude == round(fleet.homes[1].lat * 1e7)
        assert c.command(MavCmd.COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
        assert c.command(MavCmd.NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
        c.wait("EXTENDED_SYS_STATE", 10.0, landed_state=2)  # IN_AIR after the takeoff
        start = c.wait("LOCAL_POSITION_NED")
        with Streamer(c) as stream:
            stream.v = (2.0, 0.0, 0.0)
            _wait(lambda: fleet.truth(1).setpoint_age < 0.1, 2.0, "stream")
            assert c.command(MavCmd.DO_SET_MODE, 1, 6, 0) == MavResult.ACCEPTED
            deadline = time.monotonic() + 10.0
            while (lp := c.wait("LOCAL_POSITION_NED")).x - start.x < 5.0:
                assert time.monotonic() < deadline, "never got 5 m north"
            stream.v = (0.0, 0.0, 0.0)
            gp = c.wait("GLOBAL_POSITION_INT")
            n, e, _ = pymap3d.geodetic2ned(
                gp.lat * 1e-7,
                gp.lon * 1e-7,
                gp.alt * 1e-3,
                fleet.homes[1].lat,
                fleet.homes[1].lon,
                fleet.homes[1].alt,
            )
            assert n >= 5.0 - 0.2 and abs(e) < 0.05
            assert lp.x == pytest.approx(fleet.truth(1).position_ned[0], abs=0.2)
            # leave offboard while the stream still runs: hold, as an operator would
            assert c.command(MavCmd.DO_SET_MODE, 1, 4, 3) == MavResult.ACCEPTED
        assert c.command(MavCmd.NAV_LAND) == MavResult.ACCEPTED
        _wait(lambda: fleet.truth(1).landed, 20.0, "landed")
        c.wait("EXTENDED_SYS_STATE", 3.0, landed_state=1)
        assert c.command(MavCmd.COMPONENT_ARM_DISARM, 0) == MavResult.ACCEPTED
        c.wait("HEARTBEAT", 3.0, system_status=3)  # STANDBY: disarmed
        assert not fleet.truth(1).armed and not fleet.truth(0).armed
