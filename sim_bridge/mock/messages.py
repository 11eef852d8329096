"""MAVLink on the mock's wire: split datagrams into frames, decode them, build telemetry.

Pure functions and small stateful codecs, no sockets:

- :func:`parse_frames` splits a datagram into whole, CRC-checked frames (MAVLink 1 and 2)
  and counts what it had to throw away, by cause. It never raises.
- :class:`Codec` decodes a frame into a pymavlink message and packs messages into frames
  (sequence numbers, optional signing) for one sender.
- The ``build_*`` functions turn a :class:`~sim_bridge.mock.vehicle.Vehicle` into the
  telemetry PX4 sends, with PX4's units (1e-7 deg, mm, cm/s, cdeg).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from infoswarm.mavlink_frames import frame_v2, x25_crc
from sim_bridge.mock.enums import (
    GpsFixType,
    MavBatteryFunction,
    MavBatteryType,
    MavProtocolCapability,
    MavState,
    MavType,
    MsgId,
    SysStatusSensor,
)
from sim_bridge.mock.signing import IFLAG_SIGNED, SIGNATURE_BLOCK_LEN, Signer
from sim_bridge.mock.vehicle import Event, Vehicle

Message = Any  # a pymavlink MAVLink_message (pymavlink has no type information)

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_V1 = 6
HEADER_V2 = 10
CRC_EXTRA: dict[int, int] = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()}


class Drop(StrEnum):
    """Why received bytes or messages were thrown away (the counters' keys)."""

    JUNK = "junk bytes"  # bytes outside any frame (counted in bytes)
    TRUNCATED = "truncated frame"
    BAD_FLAGS = "unknown incompat flags"
    BAD_CRC = "bad CRC"
    UNKNOWN_ID = "unknown message id"
    UNDECODABLE = "undecodable payload"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed or old timestamp"
    STALE_STREAM = "new stream with a stale timestamp"
    NOT_FOR_US = "addressed to another vehicle"
    BAD_VALUE = "value not finite or out of range"
    UNSUPPORTED = "unsupported frame or type mask"
    SIGNING_REFUSED = "SETUP_SIGNING refused (armed)"


@dataclass(frozen=True)
class Frame:
    """One whole, CRC-checked MAVLink frame as it came off the wire."""

    raw: bytes
    version: int  # 1 or 2
    msgid: int
    sysid: int
    compid: int
    seq: int

    @property
    def signed(self) -> bool:
        return self.version == 2 and bool(self.raw[2] & IFLAG_SIGNED)


def _next_magic(data: bytes, start: int) -> int:
    """Index of the next MAVLink start marker at or after ``start`` (``len(data)`` if none)."""
    hits = [k for k in (data.find(MAGIC_V2, start), data.find(MAGIC_V1, start)) if k >= 0]
    return min(hits) if hits else len(data)


def parse_frames(data: bytes) -> tuple[list[Frame], Counter[Drop]]:
    """Split ``data`` into frames; count the bytes and frames that are not valid MAVLink.

    After a frame with a bad CRC, flags or length the scan resumes one byte after its
    start marker, as MAVLink's own parsers resynchronise. A frame of an unknown message id
    (its CRC cannot be checked without the id's CRC_EXTRA) is skipped whole.
    """
    frames: list[Frame] = []
    drops: Counter[Drop] = Counter()
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic not in (MAGIC_V1, MAGIC_V2):
            j = _next_magic(data, i + 1)
            drops[Drop.JUNK] += j - i
            i = j
            continue
        v2 = magic == MAGIC_V2
        header = HEADER_V2 if v2 else HEADER_V1
        if n - i < header:
            drops[Drop.TRUNCATED] += 1
            break
        plen = data[i + 1]
        sig_len = 0
        if v2:
            flags = data[i + 2]
            if flags & ~IFLAG_SIGNED:
                drops[Drop.BAD_FLAGS] += 1
                i += 1
                continue
            sig_len = SIGNATURE_BLOCK_LEN if flags & IFLAG_SIGNED else 0
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        else:
            msgid = data[i + 5]
        total = header + plen + 2 + sig_len
        if n - i < total:
            drops[Drop.TRUNCATED] += 1
            i += 1
            continue
        extra = CRC_EXTRA.get(msgid)
        if extra is None:
            drops[Drop.UNKNOWN_ID] += 1
            i += total
            continue
        end = i + header + plen
        stored = data[end] | data[end + 1] << 8
        if x25_crc(data[i + 1 : end] + bytes([extra])) != stored:
            drops[Drop.BAD_CRC] += 1
            i += 1
            continue
        raw = bytes(data[i : i + total])
        if v2:
            frames.append(Frame(raw, 2, msgid, raw[5], raw[6], raw[4]))
        else:
            frames.append(Frame(raw, 1, msgid, raw[3], raw[4], raw[2]))
        i += total
    return frames, drops


class Codec:
    """Decodes frames and packs messages for one sender (system id, component id)."""

    def __init__(self, sysid: int, compid: int = 1, signer: Signer | None = None) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True
        self.sysid, self.compid = sysid, compid
        self.signer = signer

    def decode(self, frame: Frame) -> Message | None:
        """The pymavlink message of a CRC-checked frame, or None if its payload is bad."""
        try:
            return self._mav.decode(bytearray(frame.raw))
        except Exception:  # pymavlink raises MAVError, struct.error, ValueError, ...
            return None

    def pack(self, msg: Message, now: int = 0) -> bytes:
        """One frame for ``msg``; ``now`` is the signing timestamp (used when signing)."""
        cls = type(msg)
        if any(cls.array_lengths):
            raw: bytes = msg.pack(self._mav)
        else:  # the same bytes as pymavlink's pack, without its per-call objects
            payload = cls.unpacker.pack(*[getattr(msg, name) for name in cls.ordered_fieldnames])
            raw = self._frame(cls.id, cls.crc_extra, payload)
        self._mav.seq = (self._mav.seq + 1) % 256
        if self.signer is not None:
            raw = self.signer.sign(raw, int(msg.crc_extra), now)
        return raw

    def _frame(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        """An unsigned MAVLink 2 frame (trailing zero bytes of the payload trimmed)."""
        return frame_v2(self._mav.seq, self.sysid, self.compid, msgid, crc_extra, payload)


# ---------------------------------------------------------------- telemetry builders

_SENSORS = (
    SysStatusSensor.GYRO_3D
    | SysStatusSensor.ACCEL_3D
    | SysStatusSensor.MAG_3D
    | SysStatusSensor.ABSOLUTE_PRESSURE
    | SysStatusSensor.GPS
    | SysStatusSensor.ANGULAR_RATE_CONTROL
    | SysStatusSensor.ATTITUDE_STABILIZATION
    | SysStatusSensor.YAW_POSITION
    | SysStatusSensor.Z_ALTITUDE_CONTROL
    | SysStatusSensor.XY_POSITION_CONTROL
    | SysStatusSensor.MOTOR_OUTPUTS
    | SysStatusSensor.AHRS
    | SysStatusSensor.BATTERY
    | SysStatusSensor.PREARM_CHECK
)
_CAPABILITIES = (
    MavProtocolCapability.MISSION_FLOAT
    | MavProtocolCapability.PARAM_FLOAT
    | MavProtocolCapability.MISSION_INT
    | MavProtocolCapability.COMMAND_INT
    | MavProtocolCapability.SET_POSITION_TARGET_LOCAL_NED
    | MavProtocolCapability.MAVLINK2
)
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 0xFF  # 1.15.0 release, as PX4 encodes

Geodetic = tuple[float, float, float]  # lat deg, lon deg, alt m


def _boot_ms(v: Vehicle) -> int:
    return int(v.time * 1000.0) & 0xFFFFFFFF


def _cdeg_heading(yaw: float) -> int:
    return round(math.degrees(yaw) % 360.0 * 100.0) % 36000


def build_heartbeat(v: Vehicle, geo: Geodetic) -> Message:
    rules = v.rules
    return mavlink.MAVLink_heartbeat_message(
        type=MavType.QUADROTOR,
        autopilot=rules.autopilot,
        base_mode=rules.base_mode(v.mode, v.armed),
        custom_mode=rules.custom_mode(v.mode),
        system_status=MavState.ACTIVE if v.armed else MavState.STANDBY,
        mavlink_version=3,
    )


def build_sys_status(v: Vehicle, geo: Geodetic) -> Message:
    b = v.battery
    return mavlink.MAVLink_sys_status_message(
        onboard_control_sensors_present=_SENSORS,
        onboard_control_sensors_enabled=_SENSORS,
        onboard_control_sensors_health=_SENSORS,
        load=200,
        voltage_battery=int(b.voltage * 1000.0),
        current_battery=int(b.current_a * 100.0),
        battery_remaining=round(b.remaining * 100.0),
        drop_rate_comm=0,
        errors_comm=0,
        errors_count1=0,
        errors_count2=0,
        errors_count3=0,
        errors_count4=0,
    )


def build_extended_sys_state(v: Vehicle, geo: Geodetic) -> Message:
    return mavlink.MAVLink_extended_sys_state_message(
        vtol_state=mavlink.MAV_VTOL_STATE_UNDEFINED, landed_state=int(v.landed_state)
    )


def build_attitude(v: Vehicle, geo: Geodetic) -> Message:
    # A multicopter tilts into its acceleration: pitch forward (negative) to speed up north.
    an, ae = float(v.acceleration[0]), float(v.acceleration[1])
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    forward, right = c * an + s * ae, -s * an + c * ae
    g = 9.80665
    return mavlink.MAVLink_attitude_message(
        time_boot_ms=_boot_ms(v),
        roll=math.atan2(right, g),
        pitch=-math.atan2(forward, g),
        yaw=v.yaw,
        rollspeed=0.0,
        pitchspeed=0.0,
        yawspeed=v.yaw_rate,
    )


def build_local_position_ned(v: Vehicle, geo: Geodetic) -> Message:
    p, vel = v.estimated_position, v.velocity
    return mavlink.MAVLink_local_position_ned_message(
        time_boot_ms=_boot_ms(v),
        x=float(p[0]),
        y=float(p[1]),
        z=float(p[2]),
        vx=float(vel[0]),
        vy=float(vel[1]),
        vz=float(vel[2]),
    )


def build_global_position_int(v: Vehicle, geo: Geodetic) -> Message:
    lat, lon, alt = geo
    vel = v.velocity
    return mavlink.MAVLink_global_position_int_message(
        time_boot_ms=_boot_ms(v),
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        alt=round(alt * 1000.0),
        relative_alt=round((alt - v.home.alt) * 1000.0),
        vx=round(float(vel[0]) * 100.0),
        vy=round(float(vel[1]) * 100.0),
        vz=round(float(vel[2]) * 100.0),
        hdg=_cdeg_heading(v.yaw),
    )


def build_gps_raw_int(v: Vehicle, geo: Geodetic) -> Message:
    lat, lon, alt = geo
    vel = v.velocity
    speed = math.hypot(float(vel[0]), float(vel[1]))
    cog = math.atan2(float(vel[1]), float(vel[0])) if speed > 0.1 else v.yaw
    return mavlink.MAVLink_gps_raw_int_message(
        time_usec=int(v.time * 1e6),
        fix_type=GpsFixType.FIX_3D,
        lat=round(lat * 1e7),
        lon=round(lon * 1e7),
        alt=round(alt * 1000.0),
        eph=80,
        epv=120,
        vel=round(speed * 100.0),
        cog=_cdeg_heading(cog),
        satellites_visible=12,
    )


def build_battery_status(v: Vehicle, geo: Geodetic) -> Message:
    b = v.battery
    cells = [min(65534, int(b.voltage / b.settings.cells * 1000.0))] * b.settings.cells
    cells += [65535] * (10 - len(cells))
    return mavlink.MAVLink_battery_status_message(
        id=0,
        battery_function=MavBatteryFunction.ALL,
        type=MavBatteryType.LIPO,
        temperature=32767,  # INT16_MAX: not measured
        voltages=cells[:10],
        current_battery=int(b.current_a * 100.0),
        current_consumed=int(b.consumed_mah),
        energy_consumed=-1,
        battery_remaining=round(b.remaining * 100.0),
    )


def build_home_position(v: Vehicle, geo: Geodetic) -> Message:
    h = v.home
    return mavlink.MAVLink_home_position_message(
        latitude=round(h.lat * 1e7),
        longitude=round(h.lon * 1e7),
        altitude=round(h.alt * 1000.0),
        x=0.0,
        y=0.0,
        z=0.0,
        q=[1.0, 0.0, 0.0, 0.0],
        approach_x=0.0,
        approach_y=0.0,
        approach_z=0.0,
    )


def build_autopilot_version(v: Vehicle, geo: Geodetic) -> Message:
    return mavlink.MAVLink_autopilot_version_message(
        capabilities=_CAPABILITIES,
        flight_sw_version=FLIGHT_SW_VERSION,
        middleware_sw_version=0,
        os_sw_version=0,
        board_version=0,
        flight_custom_version=[0] * 8,
        middleware_custom_version=[0] * 8,
        os_custom_version=[0] * 8,
        vendor_id=0,
        product_id=0,
        uid=0x1F50_0000 + v.sysid,
    )


Builder = Callable[[Vehicle, Geodetic], Message]

BUILDERS: dict[int, Builder] = {
    MsgId.HEARTBEAT: build_heartbeat,
    MsgId.SYS_STATUS: build_sys_status,
    MsgId.EXTENDED_SYS_STATE: build_extended_sys_state,
    MsgId.ATTITUDE: build_attitude,
    MsgId.LOCAL_POSITION_NED: build_local_position_ned,
    MsgId.GLOBAL_POSITION_INT: build_global_position_int,
    MsgId.GPS_RAW_INT: build_gps_raw_int,
    MsgId.BATTERY_STATUS: build_battery_status,
    MsgId.HOME_POSITION: build_home_position,
    MsgId.AUTOPILOT_VERSION: build_autopilot_version,
}


def build_command_ack(
    command: int, result: int, target_system: int, target_component: int
) -> Message:
    return mavlink.MAVLink_command_ack_message(
        command=command,
        result=result,
        progress=0,
        result_param2=0,
        target_system=target_system,
        target_component=target_component,
    )


def build_message_interval(message_id: int, interval_us: int) -> Message:
    return mavlink.MAVLink_message_interval_message(message_id=message_id, interval_us=interval_us)


def build_ping_reply(request: Message) -> Message:
    """PING's answer: the request's time and sequence, addressed to whoever asked."""
    return mavlink.MAVLink_ping_message(
        time_usec=request.time_usec,
        seq=request.seq,
        target_system=request.get_srcSystem(),
        target_component=request.get_srcComponent(),
    )


def build_statustext(event: Event) -> Message:
    """A vehicle event as STATUSTEXT (ASCII, at most 50 bytes), as PX4 reports refusals."""
    text = event.text.encode("ascii", errors="replace")[:50]
    return mavlink.MAVLink_statustext_message(severity=int(event.severity), text=text)


def build_timesync_reply(request: Message, boot_time_s: float) -> Message:
    """TIMESYNC's answer: our time since boot (ns) in tc1, the request's ts1 echoed."""
    return mavlink.MAVLink_timesync_message(tc1=int(boot_time_s * 1e9), ts1=request.ts1)
