"""MAVLink 2 frames packed without pymavlink's message objects (pure).

One implementation for the project: the mock vehicles' telemetry
(:class:`sim_bridge.mock.messages.Codec`) and the companion's velocity setpoint
(:mod:`companion.link.setpoints`), each on a hot path where pymavlink's generic packing
costs several times the packing itself.

An unsigned MAVLink 2 frame is the header (magic ``0xFD``, payload length, incompat and
compat flags 0, sequence, system, component, the 24-bit message id), the payload with its
trailing zero bytes dropped (one byte stays), and the X.25 checksum (CRC-16/MCRF4XX) over
everything after the magic plus the message's CRC_EXTRA: byte for byte what pymavlink
sends (tests/mock/test_messages.py, tests/companion/test_setpoints.py).
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mav

MAGIC_V2 = 0xFD
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CHECKSUM = struct.Struct("<H")
_EXTRA = tuple(bytes((k,)) for k in range(256))
_MCRF4XX = mav.mcrf4xx  # fastcrc's CRC-16/MCRF4XX when installed (pymavlink needs it), else None


def x25_crc(data: bytes) -> int:
    """MAVLink's X.25 checksum (CRC-16/MCRF4XX) of ``data``."""
    if _MCRF4XX is not None:
        fast: int = _MCRF4XX(data, 0xFFFF)
        return fast
    crc: int = mav.x25crc(data).crc
    return crc


def frame_v2(seq: int, sysid: int, compid: int, msgid: int, crc_extra: int,
             payload: bytes) -> bytes:
    """The unsigned MAVLink 2 frame of ``payload`` (the message's fields packed in wire
    order) from ``sysid``/``compid`` with sequence number ``seq``."""
    trimmed = payload.rstrip(b"\0") or payload[:1]
    body = _HEADER.pack(MAGIC_V2, len(trimmed), 0, 0, seq, sysid, compid, msgid & 0xFFFF,
                        msgid >> 16) + trimmed
    return body + _CHECKSUM.pack(x25_crc(body[1:] + _EXTRA[crc_extra]))
