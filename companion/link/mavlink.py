"""The pymavlink backend of :class:`~companion.link.base.VehicleLink` (PX4 and ArduPilot).

- MAVLink 2 (``MAVLINK20`` is set before pymavlink is imported, as pymavlink asks).
- One receive thread owns the connection's reads: it keeps the telemetry snapshot, wakes
  the command waiting for a COMMAND_ACK and the loop waiting for a position, and sends
  our HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) once a period. Writes from other threads go
  through one lock.
- Reconnection: a UDP server socket (``udpin:``) needs none, the link is back as soon as
  packets arrive again; TCP and serial connections are opened with pymavlink's
  ``autoreconnect``, and a socket error on receive reopens the connection with a backoff.
- Commands are COMMAND_LONG with ``confirmation`` counting the attempts, each attempt
  waiting ``command_timeout_s`` for its COMMAND_ACK; one command at a time.
- Setpoints: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, velocity and yaw, the
  type_mask ignoring position, acceleration and yaw rate.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from enum import StrEnum
from typing import Any

import numpy as np

from companion.errors import LinkClosedError
from companion.link.base import (
    CommandOutcome,
    CommandResult,
    FlightMode,
    GeodeticFix,
    LandedState,
    Telemetry,
    Vector,
)
from companion.link.modes import decode_mode, is_armed, set_mode_params
from companion.settings import Flavour, MavlinkSettings
from infoswarm.errors import LinkError

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: it reads this on import
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

log = logging.getLogger(__name__)

TYPE_MASK_VELOCITY_YAW = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
"""Velocity and yaw used; position, acceleration and yaw rate ignored (= 2503)."""

FORCE_DISARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm in flight
_ACK_RESULTS = {
    mav.MAV_RESULT_ACCEPTED: CommandOutcome.ACCEPTED,
    mav.MAV_RESULT_IN_PROGRESS: CommandOutcome.ACCEPTED,
}
_STREAMS = (  # message id -> wanted at the telemetry rate
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mav.MAVLINK_MSG_ID_ATTITUDE,
)


class LinkState(StrEnum):
    NEW = "new"
    OPEN = "open"
    CLOSED = "closed"


def _noop_position_hook(fix: GeodeticFix) -> None:
    del fix


class MavlinkLink:
    """One autopilot over pymavlink."""

    def __init__(
        self,
        settings: MavlinkSettings,
        telemetry_hz: float = 50.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._settings = settings
        self._telemetry_hz = telemetry_hz
        self._clock = clock
        self._state = LinkState.NEW
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self._command_lock = threading.Lock()
        self._changed = threading.Condition()  # guards the fields below
        self._tel = Telemetry(
            system_id=settings.target_system, heartbeat_at=None, heard_at=None, fix=None,
            yaw_ned=None, mode=FlightMode.UNKNOWN, custom_mode=0, armed=False,
            landed=LandedState.UNDEFINED, messages=0, bad_data=0,
        )
        self._acks: dict[int, tuple[int, int]] = {}  # command -> (result, serial)
        self._ack_serial = 0
        self._streams_requested = False
        self._started = clock()
        self.position_hook: Callable[[GeodeticFix], None] = _noop_position_hook
        self.setpoints_sent = 0
        self.handler_errors = 0

    # ---- lifecycle ----------------------------------------------------------------------

    @property
    def state(self) -> LinkState:
        return self._state

    def connect(self) -> None:
        if self._state is LinkState.CLOSED:
            raise LinkClosedError("the link was closed; make a new one")
        if self._state is LinkState.OPEN:
            return
        self._conn = self._open()
        self._state = LinkState.OPEN
        self._thread = threading.Thread(
            target=self._receive_loop, name=f"mavlink {self._settings.url}", daemon=True
        )
        self._thread.start()

    def close(self) -> None:
        if self._state is LinkState.CLOSED:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.close()
        self._state = LinkState.CLOSED
        with self._changed:
            self._changed.notify_all()

    def _open(self) -> Any:
        s = self._settings
        try:
            return mavutil.mavlink_connection(
                s.url, baud=s.baud, source_system=s.source_system,
                source_component=s.source_component, dialect="common", autoreconnect=True,
            )
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open MAVLink {s.url}: {exc}") from exc

    # ---- receiving ----------------------------------------------------------------------

    def _receive_loop(self) -> None:
        next_heartbeat = self._clock()
        backoff = 0.1
        while not self._stop.is_set():
            now = self._clock()
            if now >= next_heartbeat:
                self._send_heartbeat()
                next_heartbeat = now + self._settings.heartbeat_period_s
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.05)
            except OSError as exc:
                log.warning("MAVLink receive failed (%s); reopening in %.1f s", exc, backoff)
                if self._stop.wait(backoff):
                    break
                backoff = min(2.0, backoff * 2)
                self._reopen()
                continue
            backoff = 0.1
            if msg is None:
                continue
            try:
                self._handle(msg, self._clock())
            except Exception:  # a malformed message must not end the receive thread
                self.handler_errors += 1
                if self.handler_errors == 1:
                    log.exception("MAVLink message handler failed (logged once)")

    def _reopen(self) -> None:
        with contextlib.suppress(OSError):
            self._conn.close()
        try:
            self._conn = self._open()
        except LinkError as exc:
            log.warning("%s", exc)

    def _handle(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            with self._changed:
                self._tel = replace(self._tel, bad_data=self._tel.bad_data + 1)
            return
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT" and self._tel.system_id is None:
            if msg.autopilot == mav.MAV_AUTOPILOT_INVALID or msg.type == mav.MAV_TYPE_GCS:
                return
            with self._changed:
                self._tel = replace(self._tel, system_id=src)
            log.info("autopilot found: system %d on %s", src, self._settings.url)
        if src != self._tel.system_id:
            return
        tel = replace(self._tel, heard_at=now, messages=self._tel.messages + 1)
        fix: GeodeticFix | None = None
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != mav.MAV_COMP_ID_AUTOPILOT1:
                return
            tel = replace(
                tel, heartbeat_at=now, custom_mode=msg.custom_mode, armed=is_armed(msg.base_mode),
                mode=decode_mode(self._settings.flavour, msg.base_mode, msg.custom_mode),
            )
        elif kind == "GLOBAL_POSITION_INT":
            fix = GeodeticFix(
                lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7, alt_m=msg.alt * 1e-3,
                relative_alt_m=msg.relative_alt * 1e-3,
                velocity_ned=np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64) * 1e-2,
                heading_ned=None if msg.hdg == 65535 else math.radians(msg.hdg * 1e-2),
                received_at=now,
            )
            tel = replace(tel, fix=fix)
        elif kind == "ATTITUDE":
            tel = replace(tel, yaw_ned=float(msg.yaw))
        elif kind == "EXTENDED_SYS_STATE":
            try:
                landed = LandedState(msg.landed_state)
            except ValueError:
                landed = LandedState.UNDEFINED
            tel = replace(tel, landed=landed)
        ack_for_us = kind == "COMMAND_ACK" and getattr(msg, "target_system", 0) in (
            0, self._settings.source_system)
        with self._changed:
            if ack_for_us:
                self._ack_serial += 1
                self._acks[msg.command] = (msg.result, self._ack_serial)
            self._tel = tel
            self._changed.notify_all()
        if kind == "HEARTBEAT" and not self._streams_requested:
            self._request_streams()
        if fix is not None:
            self.position_hook(fix)

    def _request_streams(self) -> None:
        """Ask for position and attitude at the control rate (fire and forget)."""
        self._streams_requested = True
        interval_us = 1e6 / self._telemetry_hz
        for msg_id in _STREAMS:
            self._send_command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    # ---- reading ------------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        return self._tel  # immutable; replaced whole under the lock

    def wait_for_heartbeat(self, timeout_s: float) -> bool:
        deadline = self._clock() + timeout_s
        with self._changed:
            while self._tel.heartbeat_at is None:
                left = deadline - self._clock()
                if left <= 0 or self._state is not LinkState.OPEN:
                    return False
                self._changed.wait(left)
        return True

    def wait_for_position(self, after: float, timeout_s: float) -> bool:
        deadline = self._clock() + timeout_s
        with self._changed:
            while self._tel.fix is None or self._tel.fix.received_at <= after:
                left = deadline - self._clock()
                if left <= 0 or self._state is not LinkState.OPEN:
                    return False
                self._changed.wait(left)
        return True

    # ---- sending ------------------------------------------------------------------------

    def _target(self) -> tuple[int, int]:
        return (self._tel.system_id or 1), mav.MAV_COMP_ID_AUTOPILOT1

    def _send_heartbeat(self) -> None:
        with self._send_lock:
            self._conn.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE,
            )

    def _send_command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        system, component = self._target()
        with self._send_lock:
            self._conn.mav.command_long_send(system, component, command, confirmation, *p)

    def send_velocity_ned(self, velocity_ned: Vector, yaw_ned: float) -> None:
        if self._state is not LinkState.OPEN:
            raise LinkClosedError(f"link {self._settings.url} is {self._state}")
        vn, ve, vd = (float(c) for c in velocity_ned)
        if not all(math.isfinite(c) for c in (vn, ve, vd, yaw_ned)):
            raise ValueError(f"refusing a non-finite setpoint {velocity_ned}, yaw {yaw_ned}")
        system, component = self._target()
        boot_ms = int((self._clock() - self._started) * 1000) & 0xFFFFFFFF
        with self._send_lock:
            self._conn.mav.set_position_target_local_ned_send(
                boot_ms, system, component, mav.MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY_YAW,
                0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, float(yaw_ned), 0.0,
            )
        self.setpoints_sent += 1

    # ---- commands -----------------------------------------------------------------------

    def _command(self, name: str, command: int, *params: float) -> CommandResult:
        if self._state is not LinkState.OPEN or self._tel.heartbeat_at is None:
            return CommandResult(name, CommandOutcome.NOT_CONNECTED, "no autopilot heard")
        s = self._settings
        with self._command_lock:
            for attempt in range(s.command_attempts):
                with self._changed:
                    serial_before = self._ack_serial
                self._send_command_long(command, *params, confirmation=attempt)
                deadline = self._clock() + s.command_timeout_s
                with self._changed:
                    while True:
                        ack = self._acks.get(command)
                        if ack is not None and ack[1] > serial_before:
                            result = ack[0]
                            outcome = _ACK_RESULTS.get(result, CommandOutcome.REJECTED)
                            detail = mav.enums["MAV_RESULT"][result].name if (
                                result in mav.enums["MAV_RESULT"]) else str(result)
                            return CommandResult(name, outcome, detail)
                        left = deadline - self._clock()
                        if left <= 0 or self._stop.is_set():
                            break
                        self._changed.wait(left)
        return CommandResult(
            name, CommandOutcome.TIMEOUT,
            f"no COMMAND_ACK in {s.command_attempts} x {s.command_timeout_s} s",
        )

    def arm(self) -> CommandResult:
        return self._command("arm", mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, force: bool = False) -> CommandResult:
        magic = FORCE_DISARM_MAGIC if force else 0.0
        return self._command("disarm", mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, magic)

    def takeoff(self, altitude_m: float) -> CommandResult:
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            return CommandResult("takeoff", CommandOutcome.REJECTED, f"altitude {altitude_m}")
        if self._settings.flavour is Flavour.PX4:
            fix = self._tel.fix
            if fix is None:
                return CommandResult("takeoff", CommandOutcome.REJECTED, "no position yet")
            amsl = fix.alt_m - fix.relative_alt_m + altitude_m  # PX4: param7 is AMSL
            nan = math.nan  # PX4: NaN latitude, longitude and yaw mean "here, as is"
            return self._command(
                "takeoff", mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, nan, nan, nan, amsl
            )
        # ArduPilot Copter: param7 is the altitude above home, in GUIDED mode
        return self._command(
            "takeoff", mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, altitude_m
        )

    def set_mode(self, mode: FlightMode) -> CommandResult:
        try:
            params = set_mode_params(self._settings.flavour, mode)
        except ValueError as exc:
            return CommandResult(f"mode {mode}", CommandOutcome.REJECTED, str(exc))
        return self._command(f"mode {mode}", mav.MAV_CMD_DO_SET_MODE, *params)
