"""What the autopilot's telemetry says of the vehicle, for the companion's lifecycle (pure):
whether it is airborne, which flight modes each phase expects of it (any other is another
hand's), whether its takeoff is done."""

from __future__ import annotations

from companion.lifecycle import Phase
from companion.link.base import FlightMode, LandedState, Telemetry
from companion.settings import Flavour

AIRBORNE_ALT_M = 1.0  # above home: airborne, when the autopilot does not say
TAKEOFF_REACHED_M = 0.5  # the takeoff is done within this of its altitude


def airborne(tel: Telemetry) -> bool:
    """EXTENDED_SYS_STATE's landed state when the autopilot sends it, else the height
    above home."""
    if tel.landed is not LandedState.UNDEFINED:
        return tel.landed is not LandedState.ON_GROUND
    return tel.fix is not None and tel.fix.relative_alt_m > AIRBORNE_ALT_M


def expected_modes(phase: Phase, offboard_engaged: bool, flavour: Flavour) -> frozenset[FlightMode]:
    """The modes the autopilot may be in during ``phase`` at the companion's own request
    (none: every mode is; in formation, offboard only once it was engaged)."""
    if phase is Phase.IN_FORMATION:
        return frozenset({FlightMode.OFFBOARD}) if offboard_engaged else frozenset()
    if phase is Phase.HOLDING:
        return frozenset({FlightMode.HOLD})
    if phase is Phase.LANDING:
        return frozenset({FlightMode.LAND, FlightMode.RETURN})
    if phase is Phase.TAKING_OFF:
        if flavour is Flavour.ARDUPILOT:
            return frozenset({FlightMode.OFFBOARD})  # GUIDED, in which it takes off
        return frozenset({FlightMode.TAKEOFF, FlightMode.HOLD})
    return frozenset()


def takeoff_reached(altitude_m: float | None, tel: Telemetry) -> bool:
    """Within ``TAKEOFF_REACHED_M`` of the takeoff's ``altitude_m`` above home."""
    fix = tel.fix
    return (altitude_m is not None and fix is not None
            and fix.relative_alt_m >= altitude_m - TAKEOFF_REACHED_M)
