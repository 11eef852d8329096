"""Flight modes on the wire, for PX4 and ArduPilot Copter (pure tables and functions).

PX4 packs its mode into HEARTBEAT.custom_mode as ``main << 16 | sub << 24``
(``px4_custom_mode.h``) and is set with MAV_CMD_DO_SET_MODE(base=CUSTOM, main, sub).
ArduPilot Copter's custom_mode is its mode number, set with MAV_CMD_DO_SET_MODE(base=CUSTOM,
number).
"""

from __future__ import annotations

from companion.link.base import FlightMode
from companion.settings import Flavour

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

# PX4 main modes and AUTO sub-modes
PX4_MANUAL, PX4_ALTCTL, PX4_POSCTL, PX4_AUTO, PX4_ACRO, PX4_OFFBOARD, PX4_STABILIZED = range(1, 8)
PX4_AUTO_READY, PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION = 1, 2, 3, 4
PX4_AUTO_RTL, PX4_AUTO_LAND = 5, 6

_PX4_MAIN: dict[int, FlightMode] = {
    PX4_MANUAL: FlightMode.MANUAL,
    PX4_ALTCTL: FlightMode.MANUAL,
    PX4_POSCTL: FlightMode.MANUAL,
    PX4_ACRO: FlightMode.MANUAL,
    PX4_OFFBOARD: FlightMode.OFFBOARD,
    PX4_STABILIZED: FlightMode.MANUAL,
}
_PX4_AUTO: dict[int, FlightMode] = {
    PX4_AUTO_TAKEOFF: FlightMode.TAKEOFF,
    PX4_AUTO_LOITER: FlightMode.HOLD,
    PX4_AUTO_MISSION: FlightMode.MISSION,
    PX4_AUTO_RTL: FlightMode.RETURN,
    PX4_AUTO_LAND: FlightMode.LAND,
}
_PX4_SET: dict[FlightMode, tuple[int, int]] = {
    FlightMode.OFFBOARD: (PX4_OFFBOARD, 0),
    FlightMode.HOLD: (PX4_AUTO, PX4_AUTO_LOITER),
    FlightMode.TAKEOFF: (PX4_AUTO, PX4_AUTO_TAKEOFF),
    FlightMode.LAND: (PX4_AUTO, PX4_AUTO_LAND),
    FlightMode.RETURN: (PX4_AUTO, PX4_AUTO_RTL),
}

# ArduPilot Copter mode numbers
AP_STABILIZE, AP_ACRO, AP_ALT_HOLD, AP_AUTO, AP_GUIDED, AP_LOITER, AP_RTL = range(7)
AP_LAND, AP_POSHOLD, AP_BRAKE, AP_SMART_RTL = 9, 16, 17, 21

_AP_MODES: dict[int, FlightMode] = {
    AP_STABILIZE: FlightMode.MANUAL,
    AP_ACRO: FlightMode.MANUAL,
    AP_ALT_HOLD: FlightMode.MANUAL,
    AP_AUTO: FlightMode.MISSION,
    AP_GUIDED: FlightMode.OFFBOARD,
    AP_LOITER: FlightMode.HOLD,
    AP_RTL: FlightMode.RETURN,
    AP_LAND: FlightMode.LAND,
    AP_POSHOLD: FlightMode.MANUAL,
    AP_BRAKE: FlightMode.HOLD,
    AP_SMART_RTL: FlightMode.RETURN,
}
_AP_SET: dict[FlightMode, int] = {
    FlightMode.OFFBOARD: AP_GUIDED,
    FlightMode.HOLD: AP_LOITER,
    FlightMode.TAKEOFF: AP_GUIDED,  # Copter takes off in GUIDED with MAV_CMD_NAV_TAKEOFF
    FlightMode.LAND: AP_LAND,
    FlightMode.RETURN: AP_RTL,
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 main/sub mode."""
    return (main << 16) | (sub << 24)


def decode_mode(flavour: Flavour, base_mode: int, custom_mode: int) -> FlightMode:
    """The mode a HEARTBEAT reports."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return FlightMode.OTHER
    if flavour is Flavour.PX4:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        if main == PX4_AUTO:
            return _PX4_AUTO.get(sub, FlightMode.OTHER)
        return _PX4_MAIN.get(main, FlightMode.OTHER)
    return _AP_MODES.get(custom_mode, FlightMode.OTHER)


def set_mode_params(flavour: Flavour, mode: FlightMode) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE's param1..3 for ``mode``; ValueError if it cannot be set."""
    if flavour is Flavour.PX4:
        if mode not in _PX4_SET:
            raise ValueError(f"PX4 mode {mode} cannot be requested")
        main, sub = _PX4_SET[mode]
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
    if mode not in _AP_SET:
        raise ValueError(f"ArduPilot mode {mode} cannot be requested")
    return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(_AP_SET[mode]), 0.0


def is_armed(base_mode: int) -> bool:
    return bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
