"""The protocol package's errors, under the project's root (:mod:`infoswarm.errors`).

::

    ProtocolError            (infoswarm.errors)
     +-- InvalidKeyError      a mission name, UAV id or key expression that is not ours
     +-- DecodeError          bytes that are not a valid message of the expected type
     +-- TransportError       Zenoh refused or failed (open, declare, put, get, closed session)

Zenoh's own ``zenoh.ZError`` is translated into :class:`TransportError` once, in
:mod:`protocol.transport`; pydantic's ``ValidationError`` into :class:`DecodeError` once, in
:mod:`protocol.encoding`.
"""

from __future__ import annotations

from infoswarm.errors import ProtocolError


class InvalidKeyError(ProtocolError, ValueError):
    """A mission name, UAV id, sender id or key expression outside the protocol's rules."""


class DecodeError(ProtocolError):
    """Bytes that do not decode into the expected message type."""


class TransportError(ProtocolError):
    """Zenoh failed; ``operation`` says what was being done (``"open"``, ``"put"``, ...)."""

    def __init__(self, operation: str, detail: str) -> None:
        self.operation = operation
        self.detail = detail
        super().__init__(f"zenoh {operation} failed: {detail}")

__all__ = ["DecodeError", "InvalidKeyError", "ProtocolError", "TransportError"]
