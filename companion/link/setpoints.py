"""The velocity setpoint's MAVLink frame, packed without a message object (pure).

pymavlink's ``set_position_target_local_ned_send`` builds a message object of 16 fields,
packs it through its generic header, CRC and signing steps, then writes it; on every
control tick that costs several times the packing itself (docs/companion.md,
"Benchmarks"). :func:`send_setpoint` packs the same SET_POSITION_TARGET_LOCAL_NED frame
with one ``struct`` call and the project's framing (:mod:`infoswarm.mavlink_frames`, the
mock's too), the same sequence number and counters, byte for
byte what pymavlink sends (tests/companion/test_setpoints.py). A signed link, or a
parser with a send callback, goes through pymavlink as before.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: it reads this on import
from pymavlink.dialects.v20 import common as mav

from infoswarm.mavlink_frames import frame_v2

_MSG = mav.MAVLink_set_position_target_local_ned_message
_PAYLOAD = _MSG.unpacker  # struct "<IfffffffffffHBBB": the fields in wire order


def setpoint_frame(parser: Any, boot_ms: int, system: int, component: int, frame: int,
                   type_mask: int, vn: float, ve: float, vd: float, yaw: float) -> bytes:
    """The unsigned MAVLink 2 frame of the setpoint with ``parser``'s next sequence number
    and its source ids (the sequence number is not advanced here)."""
    payload: bytes = _PAYLOAD.pack(boot_ms, 0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, yaw, 0.0,
                            type_mask, system, component, frame)
    return frame_v2(parser.seq, parser.srcSystem, parser.srcComponent, _MSG.id,
                    _MSG.crc_extra, payload)


def send_setpoint(parser: Any, boot_ms: int, system: int, component: int, frame: int,
                  type_mask: int, vn: float, ve: float, vd: float, yaw: float) -> None:
    """Send the setpoint as ``parser.set_position_target_local_ned_send`` would (velocity
    and yaw; position, acceleration and yaw rate zero), with its bookkeeping."""
    if parser.signing.sign_outgoing or parser.send_callback is not None:
        parser.set_position_target_local_ned_send(
            boot_ms, system, component, frame, type_mask,
            0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, yaw, 0.0,
        )
        return
    buf = setpoint_frame(parser, boot_ms, system, component, frame, type_mask, vn, ve, vd, yaw)
    parser.file.write(buf)
    parser.seq = (parser.seq + 1) % 256
    parser.total_packets_sent += 1
    parser.total_bytes_sent += len(buf)
