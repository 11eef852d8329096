"""The pymavlink backend of :class:`~companion.link.base.VehicleLink` (PX4 and ArduPilot).

- MAVLink 2 (``MAVLINK20`` is set before pymavlink is imported, as pymavlink asks).
- One thread owns the connection's reads, the link's own or the caller's loop (a
  companion's: :mod:`companion.loop`): it keeps the telemetry snapshot, wakes the command
  waiting for a COMMAND_ACK and anyone waiting for a position, and sends our HEARTBEAT
  (MAV_TYPE_ONBOARD_CONTROLLER) once a period. Writes from other threads go through one
  lock.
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
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from companion.errors import LinkClosedError
from companion.link.arrival import ArrivalStamps
from companion.link.base import (
    CommandOutcome,
    CommandResult,
    FlightMode,
    GeodeticFix,
    LandedState,
    Telemetry,
)
from companion.link.boot_clock import BootClock
from companion.link.datagrams import parse_read
from companion.link.modes import decode_mode, is_armed, set_mode_params
from companion.link.setpoints import send_setpoint
from companion.link.signing import LinkSigning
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


class LinkState(StrEnum):
    NEW = "new"
    OPEN = "open"
    CLOSED = "closed"


READS_AT_ONCE = 64  # datagrams per read(): about a second of the autopilot's stream at most
RECEIVE_WAIT_S = 0.05  # the longest wait of one read: a stop and the heartbeat are seen
ATTITUDE_HZ = 10.0  # the yaw is needed only as a fallback (the law faces the target)


RECENT_FIXES = 16
"""Fixes a telemetry snapshot carries (``Telemetry.recent_fixes``): 0.3 s at 50 Hz, more
than a late loop leaves between two ticks."""


@dataclass
class _Live:
    """What the reading thread keeps (under the link's lock); frozen into Telemetry."""

    system_id: int | None = None
    heartbeat_at: float | None = None
    heard_at: float | None = None
    fix: GeodeticFix | None = None
    yaw_ned: float | None = None
    mode: FlightMode = FlightMode.UNKNOWN
    custom_mode: int = 0
    armed: bool = False
    landed: LandedState = LandedState.UNDEFINED
    messages: int = 0
    bad_data: int = 0
    recent_fixes: tuple[GeodeticFix, ...] = ()

    def freeze(self) -> Telemetry:
        return Telemetry(**vars(self))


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
        # The reading thread writes _live under _lock; telemetry() copies it into an immutable
        # Telemetry (cached until the next change). Waiters sleep on one of two conditions, so
        # that the control loop wakes on positions only, not on every message.
        self._lock = threading.Lock()
        self._boot_clock = BootClock()  # the fixes' own stamps on our clock
        self._arrivals = ArrivalStamps(clock)  # when a fix reached this computer (the kernel's)
        self._position_cv = threading.Condition(self._lock)
        self._event_cv = threading.Condition(self._lock)  # heartbeats, acks, closing
        self._live = _Live(system_id=settings.target_system)
        self._version = 0
        self._snapshot: tuple[int, Telemetry] | None = None
        self._acks: dict[int, tuple[int, int]] = {}  # command -> (result, serial)
        self._ack_serial = 0
        self._streams_requested = False
        self._fixes = 0  # positions received
        self._opened = 0  # connections opened
        self._next_heartbeat = 0.0
        self._backoff = 0.1  # before reopening a connection that failed
        self._reopen_at: float | None = None
        self._started = clock()
        self.setpoints_sent = 0
        self.handler_errors = 0
        self.signing = (
            LinkSigning.from_file(settings.signing_key_file, settings.signing_link_id)
            if settings.signing_key_file is not None else None
        )
        """MAVLink 2 signing (None: an unsigned link); its ``refused`` counts refusals."""

    # ---- lifecycle ----------------------------------------------------------------------

    @property
    def state(self) -> LinkState:
        return self._state

    def connect(self, *, receive_thread: bool = True) -> None:
        """Open the link and start receiving.

        With ``receive_thread`` (the default) a thread of the link's own does every read from
        now on. Without it the caller drives the reads (:meth:`read` and
        :meth:`housekeeping`, as :mod:`companion.loop` does), from one thread, at least every
        heartbeat period, and waits in its own loop (:meth:`wait_for_position` and
        :meth:`wait_for_heartbeat` refuse). A command, which waits in its own thread for its
        COMMAND_ACK, is answered through those reads.
        """
        if self._state is LinkState.CLOSED:
            raise LinkClosedError("the link was closed; make a new one")
        if self._state is LinkState.OPEN:
            return
        conn = self._open()
        if not receive_thread and conn.fd is None:
            conn.close()
            raise LinkError(f"MAVLink {self._settings.url} has no descriptor to wait on: "
                            "it needs its own receive thread")
        self._conn = conn
        self._state = LinkState.OPEN
        self._next_heartbeat = self._clock()
        if receive_thread:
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
        with self._lock:
            self._position_cv.notify_all()
            self._event_cv.notify_all()

    def _open(self) -> Any:
        s = self._settings
        try:
            conn = mavutil.mavlink_connection(
                s.url, baud=s.baud, source_system=s.source_system,
                source_component=s.source_component, dialect="common", autoreconnect=True,
            )
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open MAVLink {s.url}: {exc}") from exc
        if self.signing is not None:
            self.signing.install(conn.mav)
        self._arrivals.enable(conn.fd)
        self._opened += 1
        return conn

    # ---- receiving ----------------------------------------------------------------------
    #
    # Two ways to drive the reads: the link's own thread (connect(), the default), or the
    # caller's loop (connect(receive_thread=False)): companion.loop waits on the link's
    # descriptor with every other link it runs, calls read() when it is readable and
    # housekeeping() when that is due. The thread runs the same two calls (service()).

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            self.service(RECEIVE_WAIT_S)

    def service(self, timeout_s: float) -> None:
        """Up to ``timeout_s`` of the link's own work, in the calling thread: the heartbeat
        or a reopening when due, then a wait for bytes and a read of all that waits."""
        if self._state is not LinkState.OPEN:
            return
        now = self._clock()
        wait = max(0.0, min(timeout_s, self.housekeeping(now) - now))
        if self._reopen_at is not None:  # reopening after a backoff
            self._stop.wait(wait)
            return
        descriptor = self._descriptor()
        if descriptor is None:  # a transport without one: pymavlink's own wait
            if not self.read():
                self._conn.select(wait)
            return
        try:
            readable, _, _ = select.select([descriptor[0]], [], [], wait)
        except OSError as exc:  # the descriptor went bad
            self._failed(exc, now)
            return
        if readable:
            self.read()

    def descriptor(self) -> tuple[int, int] | None:
        """The connection's file descriptor to wait on, and how many times a connection was
        opened (a reopened one may get the same number, and must be waited on anew); None
        while it is being reopened, or for a transport without one. A link that reads on its
        own thread raises :class:`LinkError`: two readers of one socket would race."""
        if self._thread is not None:
            raise LinkError(f"MAVLink {self._settings.url} reads on its own thread: connect it "
                            "with receive_thread=False for a loop that reads it")
        if self._state is not LinkState.OPEN or self._reopen_at is not None:
            return None
        return self._descriptor()

    def _descriptor(self) -> tuple[int, int] | None:
        fd = self._conn.fd
        return None if fd is None else (int(fd), self._opened)

    def housekeeping(self, now: float) -> float:
        """Send the heartbeat and reopen a failed connection when they are due; returns
        when to call this next."""
        if self._state is not LinkState.OPEN:
            return now + RECEIVE_WAIT_S
        if self._reopen_at is not None and now >= self._reopen_at:
            self._reopen_at = None
            self._reopen(now)
        if self._reopen_at is None and now >= self._next_heartbeat:
            self._next_heartbeat = now + self._settings.heartbeat_period_s
            try:
                self._send_heartbeat()
            except OSError as exc:
                self._failed(exc, now)
        if self._reopen_at is None:
            return self._next_heartbeat
        return min(self._reopen_at, self._next_heartbeat)

    def read(self) -> bool:
        """Every datagram waiting on the connection (at most ``READS_AT_ONCE``; call it when
        its descriptor is readable: it does not wait), each message handled; True if a new
        position came.

        All of them, not one: a loop that is late (a loaded host) finds several, and one
        read per wake-up would fall behind the autopilot's stream for good, flying on older
        and older positions. Reads with the connection's own ``recv`` (which also learns a
        UDP client's address, and returns nothing once the socket is empty). Parses with
        the connection's MAVLink object, without pymavlink's per-message bookkeeping
        (``recv_match``), which costs more than the parsing on a 50 Hz link, a read of
        whole frames frame by frame (:mod:`companion.link.datagrams`). A failed read
        reopens the connection after a backoff (0.1 s, doubling to 2 s).
        """
        if self._state is not LinkState.OPEN or self._reopen_at is not None:
            return False
        conn = self._conn
        fixes = self._fixes
        for _ in range(READS_AT_ONCE):
            try:
                data = conn.recv()
            except OSError as exc:
                self._failed(exc, self._clock())
                break
            if not data:
                break
            self._backoff = 0.1
            now = self._clock()
            for msg in parse_read(conn.mav, data):  # whole frames decoded as they are
                try:
                    self._handle(msg, now)
                except Exception:  # a malformed message must not end the reads
                    self.handler_errors += 1
                    if self.handler_errors == 1:
                        log.exception("MAVLink message handler failed (logged once)")
        return self._fixes != fixes

    def _failed(self, exc: Exception, now: float) -> None:
        log.warning("MAVLink link failed (%s); reopening in %.1f s", exc, self._backoff)
        self._reopen_at = now + self._backoff
        self._backoff = min(2.0, self._backoff * 2)

    def _reopen(self, now: float) -> None:
        with contextlib.suppress(OSError):
            self._conn.close()
        try:
            self._conn = self._open()
        except LinkError as exc:
            self._failed(exc, now)

    def _handle(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        live = self._live
        if kind == "BAD_DATA":
            with self._lock:
                live.bad_data += 1
                self._version += 1
            return
        src = msg.get_srcSystem()
        if live.system_id is None:
            if kind != "HEARTBEAT" or msg.autopilot == mav.MAV_AUTOPILOT_INVALID or (
                    msg.type == mav.MAV_TYPE_GCS):
                return
            live.system_id = src
            log.info("autopilot found: system %d on %s", src, self._settings.url)
        if src != live.system_id:
            return
        with self._lock:
            self._version += 1
            live.heard_at = now
            live.messages += 1
            if kind == "GLOBAL_POSITION_INT":
                live.fix = GeodeticFix(
                    lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7, alt_m=msg.alt * 1e-3,
                    relative_alt_m=msg.relative_alt * 1e-3,
                    velocity_ned=(msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2),
                    heading_ned=None if msg.hdg == 65535 else math.radians(msg.hdg * 1e-2),
                    received_at=now,
                    taken_at=self._boot_clock.taken_at(  # mapped from its arrival
                        msg.time_boot_ms * 1e-3, self._arrivals.arrived(self._conn.fd, now)),
                )
                live.recent_fixes = (*live.recent_fixes[1 - RECENT_FIXES:], live.fix)
                self._fixes += 1
                self._position_cv.notify_all()
            elif kind == "ATTITUDE":
                live.yaw_ned = float(msg.yaw)
            elif kind == "HEARTBEAT":
                if msg.get_srcComponent() != mav.MAV_COMP_ID_AUTOPILOT1:
                    return
                live.heartbeat_at = now
                live.custom_mode = msg.custom_mode
                live.armed = is_armed(msg.base_mode)
                live.mode = decode_mode(self._settings.flavour, msg.base_mode, msg.custom_mode)
                self._event_cv.notify_all()
            elif kind == "EXTENDED_SYS_STATE":
                try:
                    live.landed = LandedState(msg.landed_state)
                except ValueError:
                    live.landed = LandedState.UNDEFINED
            elif kind == "COMMAND_ACK" and getattr(msg, "target_system", 0) in (
                    0, self._settings.source_system):
                self._ack_serial += 1
                self._acks[msg.command] = (msg.result, self._ack_serial)
                self._event_cv.notify_all()
        if kind == "HEARTBEAT" and not self._streams_requested:
            self._request_streams()

    def _request_streams(self) -> None:
        """Position at the control rate, attitude slower, no local position (unused here):
        fewer messages to parse on a small computer. Fire and forget."""
        self._streams_requested = True
        for msg_id, hz in (
            (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, self._telemetry_hz),
            (mav.MAVLINK_MSG_ID_ATTITUDE, ATTITUDE_HZ),
        ):
            self._send_command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self._send_command_long(
            mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1.0
        )

    # ---- reading ------------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        with self._lock:
            cached = self._snapshot
            if cached is not None and cached[0] == self._version:
                return cached[1]
            tel = self._live.freeze()
            self._snapshot = (self._version, tel)
            return tel

    def _wait(self, cv: threading.Condition, done: Callable[[], bool], timeout_s: float) -> bool:
        if self._thread is None and self._state is LinkState.OPEN:
            raise LinkError(f"MAVLink {self._settings.url} is read by its caller's loop "
                            "(receive_thread=False): nothing here would wake this wait")
        deadline = self._clock() + timeout_s
        with self._lock:
            while not done():
                left = deadline - self._clock()
                if left <= 0 or self._state is not LinkState.OPEN:
                    return False
                cv.wait(left)
        return True

    def wait_for_heartbeat(self, timeout_s: float) -> bool:
        return self._wait(self._event_cv, lambda: self._live.heartbeat_at is not None, timeout_s)

    def wait_for_position(self, after: float, timeout_s: float) -> bool:
        def newer() -> bool:
            fix = self._live.fix
            return fix is not None and fix.received_at > after

        return self._wait(self._position_cv, newer, timeout_s)

    # ---- sending ------------------------------------------------------------------------

    def _target(self) -> tuple[int, int]:
        return (self._live.system_id or 1), mav.MAV_COMP_ID_AUTOPILOT1

    def _send_heartbeat(self) -> None:
        with self._send_lock:
            if self.signing is not None:
                self.signing.tick(self._conn.mav)
            self._conn.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE,
            )

    def _send_command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        system, component = self._target()
        with self._send_lock:
            self._conn.mav.command_long_send(system, component, command, confirmation, *p)

    def send_velocity_ned(self, velocity_ned: Sequence[float], yaw_ned: float) -> None:
        if self._state is not LinkState.OPEN:
            raise LinkClosedError(f"link {self._settings.url} is {self._state}")
        vn, ve, vd = (float(c) for c in velocity_ned)
        if not all(math.isfinite(c) for c in (vn, ve, vd, yaw_ned)):
            raise ValueError(f"refusing a non-finite setpoint {velocity_ned}, yaw {yaw_ned}")
        system, component = self._target()
        boot_ms = int((self._clock() - self._started) * 1000) & 0xFFFFFFFF
        with self._send_lock:  # pymavlink's frame, packed without a message object
            send_setpoint(self._conn.mav, boot_ms, system, component, mav.MAV_FRAME_LOCAL_NED,
                          TYPE_MASK_VELOCITY_YAW, vn, ve, vd, float(yaw_ned))
        self.setpoints_sent += 1

    # ---- commands -----------------------------------------------------------------------

    def _command(self, name: str, command: int, *params: float) -> CommandResult:
        if self._state is not LinkState.OPEN or self._live.heartbeat_at is None:
            return CommandResult(name, CommandOutcome.NOT_CONNECTED, "no autopilot heard")
        s = self._settings
        with self._command_lock:
            for attempt in range(s.command_attempts):
                with self._lock:
                    serial_before = self._ack_serial
                self._send_command_long(command, *params, confirmation=attempt)
                deadline = self._clock() + s.command_timeout_s
                with self._lock:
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
                        self._event_cv.wait(left)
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
            fix = self._live.fix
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
