"""The one encoding of every message: JSON, through pydantic-core.

Chosen over msgpack by measurement (docs/protocol.md, "Encoding"): pydantic-core writes
and parses JSON in Rust straight from and into the models, while msgpack needs a Python
dict in between (``model_dump`` then ``packb``; ``unpackb`` then ``model_validate``), so
JSON was the faster of the two end to end, is readable in a log, and needs no extra
dependency. Floats round-trip exactly (shortest repr).
"""

from __future__ import annotations

from typing import TypeVar

import pydantic_core
from pydantic import BaseModel, ConfigDict, ValidationError

from protocol.errors import DecodeError

ENCODING = "application/json"
"""The Zenoh encoding string set on every publication."""

M = TypeVar("M", bound=BaseModel)


def encode(message: BaseModel) -> bytes:
    """The message as UTF-8 JSON bytes."""
    return pydantic_core.to_json(message)


def decode(model: type[M], data: bytes | bytearray | str) -> M:
    """Parse and validate ``data`` as ``model``; :class:`DecodeError` if it is not one."""
    try:
        return model.model_validate_json(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "<message>"
        raise DecodeError(
            f"not a {model.__name__}: {where}: {first['msg']} ({exc.error_count()} errors)"
        ) from exc


class _HeaderVersion(BaseModel):
    model_config = ConfigDict(extra="ignore")
    schema_version: int


class _VersionProbe(BaseModel):
    model_config = ConfigDict(extra="ignore")
    header: _HeaderVersion


def peek_schema_version(data: bytes | bytearray | str) -> int | None:
    """The ``header.schema_version`` of an envelope that did not decode, if it has one.

    Tells a message of another schema version (refused as ``wrong_version``) from garbage
    (refused as ``invalid``).
    """
    try:
        return _VersionProbe.model_validate_json(data).header.schema_version
    except ValidationError:
        return None
