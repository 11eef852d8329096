"""The vehicle-link interface: what the daemon needs from an autopilot, and nothing more.

Every backend (pymavlink today; MAVSDK or an in-process harness could follow) implements
:class:`VehicleLink`. Its frames are MAVLink's (geodetic position, NED velocity and yaw);
:mod:`companion.frames` converts, above this interface, in one place.

Threading: a backend receives on its own thread; :meth:`VehicleLink.telemetry` returns an
immutable snapshot and may be called from any thread. The command methods block until the
autopilot acknowledges or the deadline passes, so the daemon calls them off its control loop;
:meth:`VehicleLink.send_velocity_ned` never blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Protocol

Vec3 = tuple[float, float, float]


class FlightMode(StrEnum):
    """The autopilot's mode, as the companion understands it (either flavour)."""

    OFFBOARD = "offboard"  # PX4 offboard, ArduPilot GUIDED: our setpoints fly it
    HOLD = "hold"  # PX4 Hold (AUTO.LOITER), ArduPilot LOITER
    TAKEOFF = "takeoff"
    LAND = "land"
    RETURN = "return"  # PX4 AUTO.RTL, ArduPilot RTL
    MISSION = "mission"
    MANUAL = "manual"  # any pilot-flown mode: manual, altitude, position, stabilised
    OTHER = "other"  # a mode this table does not name
    UNKNOWN = "unknown"  # no heartbeat yet


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class GeodeticFix:
    """GLOBAL_POSITION_INT, in SI units."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
    relative_alt_m: float  # above home
    velocity_ned: Vec3  # m/s
    heading_ned: float | None  # rad, None when the autopilot does not know it
    received_at: float  # monotonic seconds, when the link read it
    taken_at: float  # monotonic seconds the autopilot had this fix (its boot stamp, mapped)


@dataclass(frozen=True)
class Telemetry:
    """A consistent snapshot of what the autopilot last said."""

    system_id: int | None  # the autopilot's MAVLink system id, once heard
    heartbeat_at: float | None  # monotonic seconds of the latest HEARTBEAT
    heard_at: float | None  # monotonic seconds of the latest message of any kind
    fix: GeodeticFix | None
    yaw_ned: float | None  # ATTITUDE.yaw, rad
    mode: FlightMode
    custom_mode: int  # HEARTBEAT.custom_mode as received
    armed: bool
    landed: LandedState
    messages: int  # messages received from the autopilot
    bad_data: int  # bytes pymavlink could not parse, in packets
    recent_fixes: tuple[GeodeticFix, ...] = ()
    """The last fixes received, oldest first, ``fix`` the last of them: a loop that runs
    late sees several between two ticks, and what needs the pose at an instant (the
    detection publisher's history) takes every one, not only the newest."""

    def heartbeat_age(self, now: float) -> float | None:
        return None if self.heartbeat_at is None else now - self.heartbeat_at


class CommandOutcome(StrEnum):
    ACCEPTED = "accepted"
    REJECTED = "rejected"  # MAV_RESULT denied, unsupported, failed, ...
    TIMEOUT = "timeout"  # no COMMAND_ACK after every attempt
    NOT_CONNECTED = "not_connected"


@dataclass(frozen=True)
class CommandResult:
    command: str
    outcome: CommandOutcome
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.outcome is CommandOutcome.ACCEPTED


class VehicleLink(Protocol):
    """One autopilot."""

    def connect(self, *, receive_thread: bool = True) -> None:
        """Open the link and start receiving; returns at once (see wait_for_heartbeat).
        Without ``receive_thread`` the caller drives the reads (the next three)."""

    def descriptor(self) -> tuple[int, int] | None:
        """The file descriptor to wait on for reads, and its connection's serial number
        (a reopened connection may get the same descriptor); None: none now."""

    def read(self) -> bool:
        """Everything waiting (the descriptor is readable), its messages handled; True: a
        new position came."""

    def housekeeping(self, now: float) -> float:
        """The link's chores that are due (heartbeat, reopening); when they are due next."""

    def wait_for_heartbeat(self, timeout_s: float) -> bool:
        """Block until the autopilot's heartbeat is heard; False on timeout."""

    def wait_for_position(self, after: float, timeout_s: float) -> bool:
        """Block until a position newer than ``after`` (monotonic) arrives; False on timeout."""

    def telemetry(self) -> Telemetry: ...

    def arm(self) -> CommandResult: ...

    def disarm(self, force: bool = False) -> CommandResult: ...

    def takeoff(self, altitude_m: float) -> CommandResult:
        """Climb to ``altitude_m`` above home in the autopilot's own takeoff."""

    def set_mode(self, mode: FlightMode) -> CommandResult:
        """OFFBOARD, HOLD, LAND or RETURN."""

    def send_velocity_ned(self, velocity_ned: Sequence[float], yaw_ned: float) -> None:
        """One setpoint: velocity (m/s, NED) and yaw (rad, NED); raises on non-finite."""

    def close(self) -> None: ...
