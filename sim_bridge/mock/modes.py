"""Flight modes: what the mock vehicle does, and how PX4 and ArduPilot Copter number it.

The vehicle's state machine works on :class:`Mode`, which says what the vehicle does. The
autopilot flavour decides how a mode is spelled on the wire:

- PX4 packs a main mode and a sub mode into HEARTBEAT's ``custom_mode``:
  ``custom_mode = main << 16 | sub << 24`` (``union px4_custom_mode`` in PX4's
  ``px4_custom_mode.h``: a reserved ``uint16``, then ``main_mode``, then ``sub_mode``). In
  MAV_CMD_DO_SET_MODE the same two numbers travel unpacked, as param2 and param3
  (``Commander::handle_command``: ``custom_main_mode = (uint8_t)cmd.param2``).
- ArduPilot Copter numbers its modes flat (``ArduCopter/mode.h``): STABILIZE 0, GUIDED 4,
  LOITER 5, RTL 6, LAND 9, ...; the number is ``custom_mode`` and DO_SET_MODE's param2.

Only the modes a pilot-less mock can fly are accepted; the others are known by number so
that a request for them is refused with the autopilot's own result rather than "unknown".
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum, IntFlag, StrEnum

from sim_bridge.mock.enums import MavResult


class Flavour(StrEnum):
    """Which autopilot the mock vehicle behaves as."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class Mode(Enum):
    """What the vehicle is doing, whatever the autopilot calls it."""

    HOLD = "hold"  # hover in place (PX4 AUTO.LOITER, ArduPilot LOITER)
    TAKEOFF = "takeoff"  # climb to the takeoff altitude, then hold
    LAND = "land"  # descend where it is, then disarm
    RTL = "rtl"  # climb, fly home, land
    OFFBOARD = "offboard"  # PX4: follow the external setpoint stream
    GUIDED = "guided"  # ArduPilot: follow external targets (velocity ones time out)
    MANUAL = "manual"  # ArduPilot STABILIZE: no pilot here, so it holds like HOLD


class ModeFlag(IntFlag):
    """MAV_MODE_FLAG: HEARTBEAT.base_mode bits."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class Px4MainMode(IntEnum):
    """``PX4_CUSTOM_MAIN_MODE`` (px4_custom_mode.h)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(IntEnum):
    """``PX4_CUSTOM_SUB_MODE_AUTO`` (px4_custom_mode.h)."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    RTGS = 7
    FOLLOW_TARGET = 8
    PRECLAND = 9


class CopterMode(IntEnum):
    """ArduPilot Copter flight mode numbers (ArduCopter/mode.h, ``Mode::Number``)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FLOWHOLD = 22
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTOROTATE = 26
    AUTO_RTL = 27
    TURTLE = 28


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """Pack PX4's main and sub mode into HEARTBEAT's 32-bit ``custom_mode``."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def px4_split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Unpack HEARTBEAT's ``custom_mode`` into PX4's ``(main, sub)``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


_PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.HOLD: (Px4MainMode.AUTO, Px4AutoSubMode.LOITER),
    Mode.TAKEOFF: (Px4MainMode.AUTO, Px4AutoSubMode.TAKEOFF),
    Mode.LAND: (Px4MainMode.AUTO, Px4AutoSubMode.LAND),
    Mode.RTL: (Px4MainMode.AUTO, Px4AutoSubMode.RTL),
    Mode.OFFBOARD: (Px4MainMode.OFFBOARD, 0),
}

# ArduPilot has no takeoff mode: NAV_TAKEOFF climbs inside GUIDED, so TAKEOFF shows as GUIDED.
_COPTER_MODES: dict[Mode, CopterMode] = {
    Mode.MANUAL: CopterMode.STABILIZE,
    Mode.GUIDED: CopterMode.GUIDED,
    Mode.TAKEOFF: CopterMode.GUIDED,
    Mode.HOLD: CopterMode.LOITER,
    Mode.RTL: CopterMode.RTL,
    Mode.LAND: CopterMode.LAND,
}
_COPTER_REQUESTABLE = {
    CopterMode.STABILIZE: Mode.MANUAL,
    CopterMode.GUIDED: Mode.GUIDED,
    CopterMode.LOITER: Mode.HOLD,
    CopterMode.RTL: Mode.RTL,
    CopterMode.LAND: Mode.LAND,
}


class ModeRequestProblem(Enum):
    """Why a mode request cannot be granted."""

    UNKNOWN = "no such mode"  # answered MAV_RESULT_DENIED
    NOT_AVAILABLE = "mode not available on the mock"  # needs an RC pilot or a mission


@dataclass(frozen=True)
class ModeRules:
    """The per-autopilot facts the vehicle and its link need."""

    flavour: Flavour
    autopilot: int  # HEARTBEAT.autopilot
    initial_mode: Mode
    refused: MavResult  # MAV_RESULT for a command that cannot be carried out now
    modes: frozenset[Mode]  # the modes this autopilot has

    def custom_mode(self, mode: Mode) -> int:
        """HEARTBEAT ``custom_mode`` for ``mode``."""
        if self.flavour is Flavour.PX4:
            return px4_custom_mode(*_PX4_MODES[mode])
        return int(_COPTER_MODES[mode])

    def base_mode(self, mode: Mode, armed: bool) -> int:
        """HEARTBEAT ``base_mode`` flags, as each autopilot sets them."""
        flags = ModeFlag.CUSTOM_MODE_ENABLED | ModeFlag.STABILIZE_ENABLED
        if armed:
            flags |= ModeFlag.SAFETY_ARMED
        if mode is Mode.MANUAL:
            flags |= ModeFlag.MANUAL_INPUT_ENABLED
        elif self.flavour is Flavour.PX4:
            flags |= ModeFlag.AUTO_ENABLED | ModeFlag.GUIDED_ENABLED
        else:
            flags |= ModeFlag.GUIDED_ENABLED
        return int(flags)

    def requested_mode(self, base_mode: int, main: int, sub: int) -> Mode | ModeRequestProblem:
        """The mode a DO_SET_MODE (param1, param2, param3) or SET_MODE asks for."""
        if not base_mode & ModeFlag.CUSTOM_MODE_ENABLED:
            return ModeRequestProblem.NOT_AVAILABLE  # base-mode-only requests: manual modes
        if self.flavour is Flavour.PX4:
            return _px4_request(main, sub)
        try:
            number = CopterMode(main)
        except ValueError:
            return ModeRequestProblem.UNKNOWN
        return _COPTER_REQUESTABLE.get(number, ModeRequestProblem.NOT_AVAILABLE)

    def mode_name(self, mode: Mode) -> str:
        """The autopilot's own name for ``mode`` (what a ground station would show)."""
        if self.flavour is Flavour.PX4:
            main, sub = _PX4_MODES[mode]
            if main == Px4MainMode.AUTO:
                return f"AUTO.{Px4AutoSubMode(sub).name}"
            return Px4MainMode(main).name
        return _COPTER_MODES[mode].name


def _px4_request(main: int, sub: int) -> Mode | ModeRequestProblem:
    for mode, (m, s) in _PX4_MODES.items():
        if main == m and (sub == s or main != Px4MainMode.AUTO):
            return mode
    if main in Px4MainMode._value2member_map_:
        if main == Px4MainMode.AUTO and sub not in Px4AutoSubMode._value2member_map_ and sub != 0:
            return ModeRequestProblem.UNKNOWN
        return ModeRequestProblem.NOT_AVAILABLE
    return ModeRequestProblem.UNKNOWN


PX4_RULES = ModeRules(
    flavour=Flavour.PX4,
    autopilot=12,  # MAV_AUTOPILOT_PX4
    initial_mode=Mode.HOLD,
    # PX4 answers a mode, arm or takeoff it cannot grant now with TEMPORARILY_REJECTED
    # (Commander::handle_command).
    refused=MavResult.TEMPORARILY_REJECTED,
    modes=frozenset(_PX4_MODES),
)

ARDUPILOT_RULES = ModeRules(
    flavour=Flavour.ARDUPILOT,
    autopilot=3,  # MAV_AUTOPILOT_ARDUPILOTMEGA
    initial_mode=Mode.MANUAL,
    # ArduPilot answers a failed mode change, arm or takeoff with MAV_RESULT_FAILED
    # (GCS_MAVLINK::handle_command_do_set_mode, handle_command_component_arm_disarm).
    refused=MavResult.FAILED,
    modes=frozenset(_COPTER_MODES),
)


def rules_for(flavour: Flavour) -> ModeRules:
    return PX4_RULES if flavour is Flavour.PX4 else ARDUPILOT_RULES
