"""The MAVLink numbers the mock uses, typed (pymavlink's constants are untyped).

Values are from MAVLink's common.xml; ``tests/mock/test_enums.py`` checks each one against
the pymavlink dialect, so a typo here cannot survive.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class MavCmd(IntEnum):
    NAV_LOITER_UNLIM = 17
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_SET_MODE = 176
    COMPONENT_ARM_DISARM = 400
    GET_MESSAGE_INTERVAL = 510
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520


class MavFrame(IntEnum):
    LOCAL_NED = 1
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9


class TypeMask(IntFlag):
    """POSITION_TARGET_TYPEMASK: a set bit means "ignore this field"."""

    X_IGNORE = 1
    Y_IGNORE = 2
    Z_IGNORE = 4
    VX_IGNORE = 8
    VY_IGNORE = 16
    VZ_IGNORE = 32
    AX_IGNORE = 64
    AY_IGNORE = 128
    AZ_IGNORE = 256
    FORCE_SET = 512
    YAW_IGNORE = 1024
    YAW_RATE_IGNORE = 2048


class SysStatusSensor(IntFlag):
    """MAV_SYS_STATUS_SENSOR bits the mock reports present, enabled and healthy."""

    GYRO_3D = 1
    ACCEL_3D = 2
    MAG_3D = 4
    ABSOLUTE_PRESSURE = 8
    GPS = 32
    ANGULAR_RATE_CONTROL = 1024
    ATTITUDE_STABILIZATION = 2048
    YAW_POSITION = 4096
    Z_ALTITUDE_CONTROL = 8192
    XY_POSITION_CONTROL = 16384
    MOTOR_OUTPUTS = 32768
    AHRS = 2097152
    BATTERY = 33554432
    PREARM_CHECK = 268435456


class MavState(IntEnum):
    STANDBY = 3
    ACTIVE = 4


class MavType(IntEnum):
    QUADROTOR = 2


class MavProtocolCapability(IntFlag):
    MISSION_FLOAT = 1
    PARAM_FLOAT = 2
    MISSION_INT = 4
    COMMAND_INT = 8
    SET_POSITION_TARGET_LOCAL_NED = 128
    MAVLINK2 = 8192


class GpsFixType(IntEnum):
    FIX_3D = 3


class MavBatteryFunction(IntEnum):
    ALL = 1


class MavBatteryType(IntEnum):
    LIPO = 1


class MavSeverity(IntEnum):
    CRITICAL = 2
    WARNING = 4
    INFO = 6


class MsgId(IntEnum):
    """Message ids the mock sends, receives or answers requests for."""

    HEARTBEAT = 0
    SYS_STATUS = 1
    PING = 4
    SET_MODE = 11
    PARAM_REQUEST_READ = 20
    PARAM_REQUEST_LIST = 21
    PARAM_VALUE = 22
    PARAM_SET = 23
    GPS_RAW_INT = 24
    ATTITUDE = 30
    LOCAL_POSITION_NED = 32
    GLOBAL_POSITION_INT = 33
    COMMAND_INT = 75
    COMMAND_LONG = 76
    COMMAND_ACK = 77
    SET_POSITION_TARGET_LOCAL_NED = 84
    TIMESYNC = 111
    STATUSTEXT = 253
    BATTERY_STATUS = 147
    AUTOPILOT_VERSION = 148
    MESSAGE_INTERVAL = 244
    EXTENDED_SYS_STATE = 245
    HOME_POSITION = 242
    SETUP_SIGNING = 256
