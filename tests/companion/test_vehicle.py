"""What the autopilot's telemetry says of the vehicle (companion.vehicle): airborne, the modes
a phase expects, the takeoff done."""

from __future__ import annotations

from dataclasses import replace

from companion.lifecycle import Phase
from companion.link.base import FlightMode, GeodeticFix, LandedState, Telemetry
from companion.settings import Flavour
from companion.vehicle import AIRBORNE_ALT_M, airborne, expected_modes, takeoff_reached


def tel(relative_alt_m: float | None, landed: LandedState = LandedState.UNDEFINED) -> Telemetry:
    fix = None if relative_alt_m is None else GeodeticFix(
        lat_deg=47.0, lon_deg=8.0, alt_m=500.0 + relative_alt_m, relative_alt_m=relative_alt_m,
        velocity_ned=(0.0, 0.0, 0.0), heading_ned=None, received_at=1.0, taken_at=1.0)
    return Telemetry(system_id=1, heartbeat_at=1.0, heard_at=1.0, fix=fix, yaw_ned=None,
                     mode=FlightMode.HOLD, custom_mode=0, armed=True, landed=landed,
                     messages=1, bad_data=0)


def test_the_landed_state_decides_and_the_height_only_without_it() -> None:
    assert airborne(tel(0.2, LandedState.IN_AIR))  # the autopilot says so, however low
    assert not airborne(tel(30.0, LandedState.ON_GROUND))
    assert airborne(tel(AIRBORNE_ALT_M + 0.1)) and not airborne(tel(AIRBORNE_ALT_M - 0.1))
    assert not airborne(tel(None))  # no fix, no landed state: not known to fly


def test_each_phase_expects_its_own_modes_and_formation_offboard_once_engaged() -> None:
    px4, ardupilot = Flavour.PX4, Flavour.ARDUPILOT
    assert expected_modes(Phase.IN_FORMATION, False, px4) == frozenset()
    assert expected_modes(Phase.IN_FORMATION, True, px4) == {FlightMode.OFFBOARD}
    assert expected_modes(Phase.HOLDING, True, px4) == {FlightMode.HOLD}
    assert expected_modes(Phase.LANDING, True, px4) == {FlightMode.LAND, FlightMode.RETURN}
    assert expected_modes(Phase.TAKING_OFF, False, px4) == {FlightMode.TAKEOFF, FlightMode.HOLD}
    assert expected_modes(Phase.TAKING_OFF, False, ardupilot) == {FlightMode.OFFBOARD}
    for phase in (Phase.READY, Phase.ARMED, Phase.LANDED, Phase.FAILSAFE):
        assert expected_modes(phase, True, px4) == frozenset()


def test_the_takeoff_is_done_half_a_metre_short_of_its_altitude() -> None:
    assert takeoff_reached(5.0, tel(4.6)) and not takeoff_reached(5.0, tel(4.4))
    assert not takeoff_reached(None, tel(10.0)) and not takeoff_reached(5.0, tel(None))
    assert takeoff_reached(5.0, replace(tel(5.0), landed=LandedState.IN_AIR))
