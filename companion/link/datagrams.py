"""The messages in one read from the autopilot, parsed frame by frame (pure of sockets).

pymavlink's ``parse_char`` walks its byte buffer through a state machine in Python, then
``decode`` checks and unpacks the frame; on a 50 Hz link the walk costs twice the decode
(docs/companion.md, "Benchmarks"). A UDP datagram from an autopilot holds whole MAVLink 2
frames, one or several, so :func:`parse_read` splits it by the frames' own length fields
and hands each frame to the same ``decode`` (CRC with its CRC_EXTRA, signature and
signing policy, payload unpacking), counting as ``parse_char`` counts. Anything else (a
frame cut across reads, MAVLink 1, a bad prefix or length, unknown incompatibility flags,
bytes left over from an earlier read) takes ``parse_char`` for the whole read, as before.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: it reads this on import
from pymavlink.dialects.v20 import common as mav

_V2 = mav.PROTOCOL_MARKER_V2
_HEADER = mav.HEADER_LEN_V2  # 10 bytes: magic, len, incompat, compat, seq, sys, comp, id x3
_SIGNED = mav.MAVLINK_IFLAG_SIGNED
_SIGNATURE = mav.MAVLINK_SIGNATURE_BLOCK_LEN


def split_frames(data: bytes) -> list[tuple[int, int]] | None:
    """``(start, end)`` of each MAVLink 2 frame if ``data`` is whole frames end to end
    (signed or not, no other incompatibility flag); None otherwise."""
    out: list[tuple[int, int]] = []
    at, n = 0, len(data)
    while at < n:
        if data[at] != _V2 or at + 3 > n:
            return None
        flags = data[at + 2]
        if flags & ~_SIGNED:
            return None
        end = at + _HEADER + data[at + 1] + 2 + (_SIGNATURE if flags & _SIGNED else 0)
        if end > n:
            return None
        out.append((at, end))
        at = end
    return out


def parse_read(parser: Any, data: bytes) -> list[Any]:
    """The messages in ``data`` (one read), through ``parser`` (a pymavlink ``MAVLink``):
    a frame that fails its checks is a ``BAD_DATA`` message, as ``parse_char`` gives it with
    robust parsing on."""
    frames = split_frames(data) if parser.buf_len() == 0 else None
    if not frames:
        msgs = []
        msg = parser.parse_char(data)
        while msg is not None:
            msgs.append(msg)
            msg = parser.parse_char(b"")
        return msgs
    parser.total_bytes_received += len(data)
    out = []
    for start, end in frames:
        frame = bytearray(data[start:end])
        try:
            msg = parser.decode(frame)
        except mav.MAVError as reason:
            msg = mav.MAVLink_bad_data(frame, reason.message)
            parser.total_receive_errors += 1
        parser.total_packets_received += 1
        out.append(msg)
    return out
