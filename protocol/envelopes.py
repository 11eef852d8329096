"""The envelopes a publisher sends: one header stream per key, and the bytes of each message.

Every put of a publisher wraps its body in a fresh :class:`~protocol.messages.Envelope`
(a header with the next seq and the send time). Validating a new ``Header`` and
``Envelope`` model for that, on every state of a 50 Hz loop, costs more than the JSON
(docs/companion.md, "Benchmarks"); what they would check is known here already: the
sender and the boot id are validated once, when the stream is made, the seq is this
stream's counter, and the stamp is the mission clock's. So :meth:`HeaderStream.encode`
writes the header's JSON itself around the body's (pydantic-core's own encoding of each
value), the same bytes as ``encode(Envelope(header=..., body=...))`` (tests/protocol:
byte for byte), and falls back to building the models for anything the fast path does not
vouch for (a body of another type than the stream's, a stamp out of the header's range),
so that the models' checks still raise there.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import pydantic_core
from pydantic import BaseModel

from protocol.encoding import encode
from protocol.messages import MAX_SEQ, SCHEMA_VERSION, Envelope, Header

Clock = Callable[[], float]

_STAMP_MAX = 1e11  # Header.stamp's range (UnixTime): 0 .. 1e11 s


class HeaderStream:
    """The headers of one key's stream: sequence numbers and stamps.

    One per key and transport, shared by every publisher on that key (and the plan
    queryable's answers), so that two publishers on one key never repeat a seq. Hold
    ``lock`` from :meth:`next` (or :meth:`encode`) until the message has left, so that
    seqs leave in order.
    """

    def __init__(self, sender: str, boot: str, clock: Clock) -> None:
        # the models' own checks on what stays fixed for the stream (pattern, length)
        Header(schema_version=SCHEMA_VERSION, sender=sender, boot=boot, seq=0, stamp=0.0)
        self._sender = sender
        self._boot = boot
        self._clock = clock
        self.lock = threading.Lock()
        self._seq = 0
        self._prefix = (
            b'{"header":{"schema_version":' + pydantic_core.to_json(SCHEMA_VERSION)
            + b',"sender":' + pydantic_core.to_json(sender)
            + b',"boot":' + pydantic_core.to_json(boot) + b',"seq":'
        )

    def next(self) -> Header:
        """The next header (``lock`` held by the caller)."""
        seq = self._seq
        self._seq += 1
        return Header(
            schema_version=SCHEMA_VERSION,
            sender=self._sender,
            boot=self._boot,
            seq=seq,
            stamp=self._clock(),
        )

    def encode(self, envelope: type[Envelope[BaseModel]], body: BaseModel,
               body_type: type[BaseModel]) -> bytes:
        """``body`` in the next header's envelope, as bytes (``lock`` held by the caller).
        ``envelope`` is ``Envelope[body_type]``, used when the fast path does not apply."""
        seq = self._seq
        stamp = float(self._clock())  # a float field's value, as the model would hold it
        if type(body) is not body_type or not (0.0 <= stamp <= _STAMP_MAX) or seq > MAX_SEQ:
            return encode(envelope(header=self.next(), body=body))
        self._seq = seq + 1
        return b"".join((
            self._prefix, str(seq).encode(), b',"stamp":', pydantic_core.to_json(stamp),
            b'},"body":', pydantic_core.to_json(body), b"}",
        ))
