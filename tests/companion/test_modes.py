"""Flight modes on the wire, from PX4's px4_custom_mode.h and ArduCopter's mode numbers."""

from __future__ import annotations

import pytest

from companion.link.base import FlightMode
from companion.link.modes import decode_mode, px4_custom_mode, set_mode_params
from companion.settings import Flavour

CUSTOM = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@pytest.mark.parametrize(
    ("custom_mode", "mode"),
    [
        (0x0006_0000, FlightMode.OFFBOARD),  # main 6
        (0x0304_0000, FlightMode.HOLD),  # AUTO (4) . LOITER (3)
        (0x0204_0000, FlightMode.TAKEOFF),
        (0x0604_0000, FlightMode.LAND),
        (0x0504_0000, FlightMode.RETURN),
        (0x0404_0000, FlightMode.MISSION),
        (0x0003_0000, FlightMode.MANUAL),  # POSCTL
        (0x0009_0000, FlightMode.OTHER),
    ],
)
def test_px4_heartbeat_modes(custom_mode: int, mode: FlightMode) -> None:
    assert decode_mode(Flavour.PX4, CUSTOM | 128, custom_mode) is mode


@pytest.mark.parametrize(
    ("number", "mode"),
    [(4, FlightMode.OFFBOARD), (5, FlightMode.HOLD), (9, FlightMode.LAND),
     (6, FlightMode.RETURN), (0, FlightMode.MANUAL), (17, FlightMode.HOLD), (99, FlightMode.OTHER)],
)
def test_ardupilot_heartbeat_modes(number: int, mode: FlightMode) -> None:
    assert decode_mode(Flavour.ARDUPILOT, CUSTOM, number) is mode


@pytest.mark.parametrize("mode", [FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.TAKEOFF,
                                  FlightMode.LAND, FlightMode.RETURN])
def test_requests_decode_back_to_themselves(mode: FlightMode) -> None:
    base, main, sub = set_mode_params(Flavour.PX4, mode)
    assert base == CUSTOM
    assert decode_mode(Flavour.PX4, CUSTOM, px4_custom_mode(int(main), int(sub))) is mode
    _, number, _ = set_mode_params(Flavour.ARDUPILOT, mode)
    decoded = decode_mode(Flavour.ARDUPILOT, CUSTOM, int(number))
    # Copter takes off inside GUIDED, so a takeoff request reads back as GUIDED (offboard)
    assert decoded is (FlightMode.OFFBOARD if mode is FlightMode.TAKEOFF else mode)


def test_no_custom_flag_is_other_and_manual_cannot_be_requested() -> None:
    assert decode_mode(Flavour.PX4, 128, 0x0006_0000) is FlightMode.OTHER
    with pytest.raises(ValueError, match="cannot be requested"):
        set_mode_params(Flavour.PX4, FlightMode.MANUAL)
