"""MAVLink 2 message signing: sign outgoing frames, verify incoming ones, done in the right order.

One implementation for the project: the mock vehicles (:mod:`sim_bridge.mock`) and the
companion (:mod:`companion.link.signing`) both use it.

A signed frame carries 13 more bytes after the CRC: ``link_id`` (1), ``timestamp`` (6, little
endian, units of 10 us since 2015-01-01 00:00 UTC) and ``signature`` (6): the first 6 bytes
of ``SHA-256(secret_key + header + payload + crc + link_id + timestamp)``. The incompat flag
``0x01`` in the header marks it (and is covered by the CRC).

:class:`Verifier` checks the signature first, with :func:`hmac.compare_digest`, and only a
frame that passes may move its stream's timestamp. pymavlink 2.4.50's
``MAVLink.check_signature`` stores the timestamp before it compares the signature, so one
forged frame with a far-future timestamp (no key needed) makes every later genuine frame of
that stream look replayed: the real sender is locked out. ``tests/mock/test_signing.py``
mounts exactly that attack on both.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from enum import StrEnum

from pymavlink.dialects.v20.common import x25crc

SIGNING_EPOCH_UNIX = 1420070400  # 2015-01-01T00:00:00Z
TICKS_PER_SECOND = 100_000  # the timestamp counts 10 us ticks
SIGNATURE_BLOCK_LEN = 13
IFLAG_SIGNED = 0x01
# A stream the verifier has not seen is accepted if its timestamp is at most one minute
# behind the local clock (MAVLink signing spec, "Accepting signed packets").
NEW_STREAM_MAX_LAG = 60 * TICKS_PER_SECOND


def signing_timestamp(unix_time: float) -> int:
    """The signing timestamp (10 us ticks since 2015-01-01 UTC) of a Unix time."""
    return max(0, int((unix_time - SIGNING_EPOCH_UNIX) * TICKS_PER_SECOND))


def signature(key: bytes, signed_part: bytes) -> bytes:
    """The 6-byte signature over a frame up to and including its timestamp."""
    return hashlib.sha256(key + signed_part).digest()[:6]


def sign_frame(unsigned: bytes, crc_extra: int, key: bytes, link_id: int, timestamp: int) -> bytes:
    """Sign an unsigned MAVLink 2 frame: set the flag, redo the CRC, append the block."""
    if len(unsigned) < 12 or unsigned[0] != 0xFD or unsigned[2] & IFLAG_SIGNED:
        raise ValueError("expected an unsigned MAVLink 2 frame")
    frame = bytearray(unsigned[:-2])
    frame[2] |= IFLAG_SIGNED
    crc = x25crc(bytes(frame[1:]) + bytes([crc_extra])).crc
    frame += struct.pack("<H", crc)
    frame += struct.pack("<BQ", link_id, timestamp)[:7]
    frame += signature(key, bytes(frame))
    return bytes(frame)


class Check(StrEnum):
    """What the verifier made of a frame."""

    OK = "ok"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed or old timestamp"
    STALE_STREAM = "new stream with a stale timestamp"


class Verifier:
    """Checks incoming signed frames against one key; keeps a timestamp per stream.

    A stream is ``(link_id, system id, component id)``. Its timestamp only moves on a frame
    whose signature verified.
    """

    def __init__(self, key: bytes) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        self._key = key
        self.streams: dict[tuple[int, int, int], int] = {}

    def check(self, raw: bytes, now: int) -> Check:
        """Verify one whole frame ``raw``; ``now`` is the local signing timestamp."""
        if len(raw) < 12 + SIGNATURE_BLOCK_LEN or raw[0] != 0xFD or not raw[2] & IFLAG_SIGNED:
            return Check.UNSIGNED
        expected = signature(self._key, raw[:-6])
        if not hmac.compare_digest(expected, raw[-6:]):
            return Check.BAD_SIGNATURE
        link_id = raw[-13]
        timestamp = int.from_bytes(raw[-12:-6], "little")
        stream = (link_id, raw[5], raw[6])
        last = self.streams.get(stream)
        if last is not None:
            if timestamp <= last:
                return Check.REPLAYED
        elif timestamp + NEW_STREAM_MAX_LAG < now:
            return Check.STALE_STREAM
        self.streams[stream] = timestamp
        return Check.OK


class Signer:
    """Signs a sender's outgoing frames with a strictly increasing timestamp."""

    def __init__(self, key: bytes, link_id: int = 0) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        self._key = key
        self.link_id = link_id
        self._last = 0

    def sign(self, unsigned: bytes, crc_extra: int, now: int) -> bytes:
        self._last = max(self._last + 1, now)
        return sign_frame(unsigned, crc_extra, self._key, self.link_id, self._last)
