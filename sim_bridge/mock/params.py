"""The autopilot parameters the mock exposes over the MAVLink parameter protocol.

A small table per flavour maps a parameter name onto a field of
:class:`~sim_bridge.mock.settings.FlightSettings`; setting one re-validates the settings
(so the ranges there hold) and changes how the vehicle flies at once. Read-only entries
report what a client often checks (SYS_HITL, the system id). Pure: no I/O.

Integer parameters travel as PX4 sends them, their 32 bits reinterpreted as the float
field ("bytewise"); ArduPilot sends them cast to float.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import ValidationError
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.mock.messages import Message
from sim_bridge.mock.modes import Flavour
from sim_bridge.mock.settings import FlightSettings, LossAction
from sim_bridge.mock.vehicle import Vehicle

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32

# COM_OBL_RC_ACT: 0 Position (falls back to Hold without RC), 3 Return, 4 Land, 5 Hold
_LOSS_ACTION_TO_PX4 = {LossAction.HOLD: 0, LossAction.RTL: 3, LossAction.LAND: 4}
_PX4_TO_LOSS_ACTION = {
    0: LossAction.HOLD,
    3: LossAction.RTL,
    4: LossAction.LAND,
    5: LossAction.HOLD,
}


@dataclass(frozen=True)
class Param:
    """One parameter: its name, wire type, and how it reads and writes the vehicle."""

    name: str
    kind: int  # REAL32 or INT32
    read: Callable[[Vehicle], float]
    write: Callable[[Vehicle, float], bool] | None = None  # None: read-only


def _field(name: str, field: str, scale: float = 1.0) -> Param:
    def read(v: Vehicle) -> float:
        return float(getattr(v.flight, field)) * scale

    def write(v: Vehicle, value: float) -> bool:
        return _update(v, **{field: value / scale})

    return Param(name, REAL32, read, write)


def _update(v: Vehicle, **change: object) -> bool:
    try:
        flight = FlightSettings.model_validate({**v.flight.model_dump(), **change})
    except ValidationError:
        return False
    v.update_flight(flight)
    return True


def _loss_action() -> Param:
    def write(v: Vehicle, value: float) -> bool:
        action = _PX4_TO_LOSS_ACTION.get(int(value)) if value.is_integer() else None
        return action is not None and _update(v, offboard_loss_action=action)

    return Param(
        "COM_OBL_RC_ACT",
        INT32,
        lambda v: float(_LOSS_ACTION_TO_PX4[v.flight.offboard_loss_action]),
        write,
    )


def _constant(name: str, read: Callable[[Vehicle], float]) -> Param:
    return Param(name, INT32, read)


PX4_PARAMS: tuple[Param, ...] = (
    _field("COM_OF_LOSS_T", "offboard_loss_timeout_s"),
    _loss_action(),
    _field("COM_DISARM_LAND", "disarm_after_land_s"),
    _field("COM_DISARM_PRFLT", "disarm_preflight_s"),
    _field("MIS_TAKEOFF_ALT", "takeoff_altitude_m"),
    _field("MPC_ACC_HOR", "a_max"),
    _field("MPC_LAND_SPEED", "land_speed"),
    _field("MPC_TKO_SPEED", "takeoff_speed"),
    _field("MPC_XY_CRUISE", "cruise_speed"),
    _field("MPC_XY_P", "position_gain"),
    _field("MPC_XY_VEL_MAX", "v_xy_max"),
    _field("MPC_YAWRAUTO_MAX", "yaw_rate_max_deg_s"),
    _field("MPC_Z_VEL_MAX_DN", "v_down_max"),
    _field("MPC_Z_VEL_MAX_UP", "v_up_max"),
    _field("RTL_RETURN_ALT", "rtl_altitude_m"),
    _constant("MAV_SYS_ID", lambda v: float(v.sysid)),
    _constant("SYS_HITL", lambda v: 0.0),
)

ARDUPILOT_PARAMS: tuple[Param, ...] = (
    _field("LAND_SPEED", "land_speed", scale=100.0),  # cm/s
    _field("RTL_ALT", "rtl_altitude_m", scale=100.0),  # cm
    _field("WPNAV_ACCEL", "a_max", scale=100.0),  # cm/s^2
    _field("WPNAV_SPEED", "cruise_speed", scale=100.0),  # cm/s
    _field("WPNAV_SPEED_DN", "v_down_max", scale=100.0),
    _field("WPNAV_SPEED_UP", "v_up_max", scale=100.0),
    _constant("SYSID_THISMAV", lambda v: float(v.sysid)),
)


def params_for(flavour: Flavour) -> tuple[Param, ...]:
    return PX4_PARAMS if flavour is Flavour.PX4 else ARDUPILOT_PARAMS


def encode(value: float, kind: int, flavour: Flavour) -> float:
    """The PARAM_VALUE.param_value float carrying ``value``."""
    if kind == INT32 and flavour is Flavour.PX4:
        result: float = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return result
    return value


def decode(raw: float, kind: int, flavour: Flavour) -> float | None:
    """The value a PARAM_SET.param_value carries, or None if it is not a usable number."""
    if kind == INT32 and flavour is Flavour.PX4:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return raw if math.isfinite(raw) else None


def param_value(v: Vehicle, index: int) -> Message:
    """PARAM_VALUE of the vehicle's parameter number ``index``."""
    table = params_for(v.rules.flavour)
    p = table[index]
    return mavlink.MAVLink_param_value_message(
        param_id=p.name.encode("ascii"),
        param_value=encode(p.read(v), p.kind, v.rules.flavour),
        param_type=p.kind,
        param_count=len(table),
        param_index=index,
    )


def find(v: Vehicle, name: str, index: int) -> int | None:
    """The table index of a parameter named ``name`` (or at ``index`` if it is >= 0)."""
    table = params_for(v.rules.flavour)
    if index >= 0:
        return index if index < len(table) else None
    for i, p in enumerate(table):
        if p.name == name:
            return i
    return None


def set_param(v: Vehicle, index: int, raw: float) -> bool:
    """PARAM_SET: True if the value was taken (the reply always reports the current one)."""
    p = params_for(v.rules.flavour)[index]
    value = decode(raw, p.kind, v.rules.flavour)
    return p.write is not None and value is not None and p.write(v, value)
