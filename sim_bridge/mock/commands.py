"""What the mock autopilot does with each MAVLink message it receives. Pure, no sockets.

:class:`CommandHandler` maps a decoded message onto :class:`~sim_bridge.mock.vehicle.Vehicle`
calls and returns the replies (COMMAND_ACK, requested messages), or the reason it dropped
the message. Results follow PX4's Commander and MavlinkReceiver (ArduPilot's where the
flavour says so); see docs/mock.md for the table.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.mock import params
from sim_bridge.mock.enums import MavCmd, MavFrame, MavResult, MavSeverity, MsgId, TypeMask
from sim_bridge.mock.messages import (
    BUILDERS,
    Drop,
    Geodetic,
    Message,
    build_command_ack,
    build_message_interval,
    build_ping_reply,
    build_timesync_reply,
)
from sim_bridge.mock.modes import Flavour, ModeRequestProblem, px4_split_custom_mode
from sim_bridge.mock.telemetry import Schedule
from sim_bridge.mock.vehicle import FORCE_MAGIC, Setpoint, Vehicle

MAX_POSITION_M = 100_000.0  # a setpoint further than this from home is garbage
MAX_SPEED_M_S = 100.0
MAX_YAW_RATE = 100.0  # rad/s

# plain ints: IntFlag arithmetic costs microseconds, and this runs for every setpoint
_POS_BITS = tuple(int(b) for b in (TypeMask.X_IGNORE, TypeMask.Y_IGNORE, TypeMask.Z_IGNORE))
_VEL_BITS = tuple(int(b) for b in (TypeMask.VX_IGNORE, TypeMask.VY_IGNORE, TypeMask.VZ_IGNORE))
_YAW_IGNORE = int(TypeMask.YAW_IGNORE)
_YAW_RATE_IGNORE = int(TypeMask.YAW_RATE_IGNORE)
_ARDUPILOT_FRAMES = (
    MavFrame.LOCAL_NED,
    MavFrame.LOCAL_OFFSET_NED,
    MavFrame.BODY_NED,
    MavFrame.BODY_OFFSET_NED,
)


@dataclass
class Outcome:
    """The replies to send and, if the message was refused, why."""

    replies: list[Message] = field(default_factory=list)
    dropped: Drop | None = None


class CommandHandler:
    """Applies one vehicle's incoming messages; ``geodetic`` gives its position for replies."""

    def __init__(
        self,
        vehicle: Vehicle,
        schedule: Schedule,
        geodetic: Callable[[], Geodetic],
        compid: int = 1,
    ) -> None:
        self.vehicle = vehicle
        self.schedule = schedule
        self.geodetic = geodetic
        self.compid = compid

    def handle(self, msg: Message) -> Outcome:
        msgid = msg.get_msgId()
        if msgid in (MsgId.COMMAND_LONG, MsgId.COMMAND_INT):
            return self._command(msg, msgid == MsgId.COMMAND_INT)
        if msgid == MsgId.SET_POSITION_TARGET_LOCAL_NED:
            return self._setpoint(msg)
        if msgid == MsgId.SET_MODE:
            return self._set_mode_message(msg)
        if msgid in (MsgId.PARAM_REQUEST_LIST, MsgId.PARAM_REQUEST_READ, MsgId.PARAM_SET):
            return self._param(msg, msgid)
        if msgid == MsgId.TIMESYNC and msg.tc1 == 0:  # a request: answer with our clock
            return Outcome(replies=[build_timesync_reply(msg, self.vehicle.time)])
        if msgid == MsgId.PING and msg.target_system == 0 and msg.target_component == 0:
            return Outcome(replies=[build_ping_reply(msg)])  # a ping request: echo it back
        return Outcome()  # heartbeats and everything else: nothing to do

    # ------------------------------------------------------------ addressing

    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if target_system not in (0, self.vehicle.sysid):
            return False
        return target_component is None or target_component in (0, self.compid)

    # ------------------------------------------------------------ commands

    def _command(self, msg: Message, is_int: bool) -> Outcome:
        if not self._for_us(msg.target_system, msg.target_component):
            return Outcome(dropped=Drop.NOT_FOR_US)
        if is_int:
            params = [
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
            ]
        else:
            params = [
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            ]
        extra: list[Message] = []
        result = self._run(int(msg.command), [float(p) for p in params], extra)
        ack = build_command_ack(
            msg.command, int(result), msg.get_srcSystem(), msg.get_srcComponent()
        )
        return Outcome(replies=[*extra, ack])

    def _run(self, command: int, p: list[float], extra: list[Message]) -> MavResult:
        v = self.vehicle
        if command == MavCmd.COMPONENT_ARM_DISARM:
            force = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
            if not math.isfinite(p[0]) or round(p[0]) not in (0, 1):
                return MavResult.DENIED
            return v.arm(force) if round(p[0]) == 1 else v.disarm(force)
        if command == MavCmd.DO_SET_MODE:
            if not all(math.isfinite(x) and 0 <= x < 2**32 for x in p[:3]):
                return MavResult.DENIED
            return self._set_mode(int(p[0]), int(p[1]), int(p[2]))
        if command == MavCmd.NAV_TAKEOFF:
            return v.takeoff(self._takeoff_altitude(p[6]))
        if command == MavCmd.NAV_LAND:
            return v.land()
        if command == MavCmd.NAV_RETURN_TO_LAUNCH:
            return v.return_to_launch()
        if command in (MavCmd.REQUEST_MESSAGE, MavCmd.REQUEST_AUTOPILOT_CAPABILITIES):
            msgid = MsgId.AUTOPILOT_VERSION if command != MavCmd.REQUEST_MESSAGE else p[0]
            return self._request(msgid, extra)
        if command == MavCmd.SET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return MavResult.DENIED
            return self.schedule.set_interval(int(p[0]), p[1], v.time)
        if command == MavCmd.GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]) or int(p[0]) not in BUILDERS:
                return MavResult.DENIED
            extra.append(build_message_interval(int(p[0]), self.schedule.interval_us(int(p[0]))))
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def _takeoff_altitude(self, param7: float) -> float | None:
        """Takeoff altitude above home: PX4's param7 is AMSL, ArduPilot's relative."""
        if not math.isfinite(param7):
            return None  # the autopilot's default takeoff altitude
        if self.vehicle.rules.flavour is Flavour.PX4:
            return param7 - self.vehicle.home.alt
        return param7

    def _request(self, msgid: float, extra: list[Message]) -> MavResult:
        builder = BUILDERS.get(int(msgid)) if math.isfinite(msgid) else None
        if builder is None:
            return MavResult.DENIED  # PX4: no such stream
        extra.append(builder(self.vehicle, self.geodetic()))
        return MavResult.ACCEPTED

    def _set_mode(self, base_mode: int, main: int, sub: int) -> MavResult:
        v = self.vehicle
        mode = v.rules.requested_mode(base_mode, main, sub)
        if mode is ModeRequestProblem.UNKNOWN:
            return MavResult.DENIED
        if mode is ModeRequestProblem.NOT_AVAILABLE:
            return v.rules.refused
        return v.set_mode(mode)

    def _set_mode_message(self, msg: Message) -> Outcome:
        if not self._for_us(msg.target_system, None):
            return Outcome(dropped=Drop.NOT_FOR_US)
        if self.vehicle.rules.flavour is Flavour.PX4:
            main, sub = px4_split_custom_mode(msg.custom_mode)
        else:
            main, sub = msg.custom_mode, 0
        self._set_mode(msg.base_mode, main, sub)
        return Outcome()

    # ------------------------------------------------------------ parameters

    def _param(self, msg: Message, msgid: int) -> Outcome:
        if not self._for_us(msg.target_system, msg.target_component):
            return Outcome(dropped=Drop.NOT_FOR_US)
        v = self.vehicle
        if msgid == MsgId.PARAM_REQUEST_LIST:
            count = len(params.params_for(v.rules.flavour))
            return Outcome(replies=[params.param_value(v, i) for i in range(count)])
        name = _param_name(msg.param_id)
        index = params.find(v, name, msg.param_index if msgid == MsgId.PARAM_REQUEST_READ else -1)
        if index is None:
            return Outcome()  # an unknown parameter gets no answer, as on PX4
        if msgid == MsgId.PARAM_SET and not params.set_param(v, index, float(msg.param_value)):
            v.note("param refused", name, MavSeverity.WARNING)
        return Outcome(replies=[params.param_value(v, index)])

    # ------------------------------------------------------------ setpoints

    def _setpoint(self, msg: Message) -> Outcome:
        if not self._for_us(msg.target_system, msg.target_component):
            return Outcome(dropped=Drop.NOT_FOR_US)
        sp = setpoint_from_message(msg, self.vehicle.rules.flavour)
        if isinstance(sp, Drop):
            return Outcome(dropped=sp)
        self.vehicle.setpoint(sp)
        return Outcome()


def setpoint_from_message(msg: Message, flavour: Flavour = Flavour.PX4) -> Setpoint | Drop:
    """A SET_POSITION_TARGET_LOCAL_NED as a :class:`Setpoint`, honouring its type_mask.

    Fields the mask ignores are not looked at (MAVSDK sends NaN there); a used field must
    be finite and within range. Acceleration is not flown: a setpoint that uses only
    acceleration is refused, and acceleration next to position or velocity is ignored.

    Frames: PX4 takes MAV_FRAME_LOCAL_NED, and MAV_FRAME_BODY_NED for velocity. ArduPilot
    also takes LOCAL_OFFSET_NED (position relative to the vehicle) and BODY_NED /
    BODY_OFFSET_NED (position relative to the vehicle, both turned by its heading),
    as its "Copter Commands in Guided Mode" page describes.
    """
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    # plain floats, not 3-element arrays, until the end: at 50 Hz per vehicle this parse is
    # a sixth of a 48-vehicle mock's time (py-spy) with numpy on each axis
    nan = math.nan
    pos = [nan if mask & bit else float(x)
           for bit, x in zip(_POS_BITS, (msg.x, msg.y, msg.z), strict=True)]
    vel = [nan if mask & bit else float(x)
           for bit, x in zip(_VEL_BITS, (msg.vx, msg.vy, msg.vz), strict=True)]
    yaw = None if mask & _YAW_IGNORE else float(msg.yaw)
    yaw_rate = None if mask & _YAW_RATE_IGNORE else float(msg.yaw_rate)
    used_p = [x for bit, x in zip(_POS_BITS, pos, strict=True) if not mask & bit]
    used_v = [x for bit, x in zip(_VEL_BITS, vel, strict=True) if not mask & bit]
    if not used_p and not used_v:
        return Drop.UNSUPPORTED  # acceleration or yaw only: not flown by the mock
    body = frame in (MavFrame.BODY_NED, MavFrame.BODY_OFFSET_NED)
    if flavour is Flavour.PX4:
        if frame not in (MavFrame.LOCAL_NED, MavFrame.BODY_NED) or (body and used_p):
            return Drop.UNSUPPORTED
    elif frame not in _ARDUPILOT_FRAMES:
        return Drop.UNSUPPORTED
    values = [*used_p, *used_v]
    if yaw is not None:
        values.append(yaw)
    if yaw_rate is not None:
        values.append(yaw_rate)
    if not all(math.isfinite(x) for x in values):
        return Drop.BAD_VALUE
    if any(abs(x) > MAX_POSITION_M for x in used_p) or any(
            abs(x) > MAX_SPEED_M_S for x in used_v):
        return Drop.BAD_VALUE
    if yaw_rate is not None and abs(yaw_rate) > MAX_YAW_RATE:
        return Drop.BAD_VALUE
    offset = frame != MavFrame.LOCAL_NED
    return Setpoint(
        position=np.array(pos), velocity=np.array(vel), yaw=yaw, yaw_rate=yaw_rate, body=body,
        offset=offset,
    )


def _param_name(raw: bytes | str) -> str:
    """PARAM_*.param_id: up to 16 chars, NUL-padded (pymavlink may give bytes or str)."""
    text = raw.decode("ascii", errors="replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\x00", 1)[0]
