"""How a process joins the Zenoh network: its mode and endpoints, checked before any session.

Pure settings (no ``zenoh`` import: :mod:`protocol.transport` turns them into a Zenoh
config and opens the session), read from the ``[zenoh]`` table of every process's settings
file and from ``--set zenoh.*``.
"""

from __future__ import annotations

import re
from enum import StrEnum
from typing import Self

from pydantic import BaseModel, ConfigDict, Field, FilePath, field_validator, model_validator

_ENDPOINT = re.compile(r"[a-z][a-z0-9-]*/\S+")
"""A Zenoh locator: ``<protocol>/<address>``, e.g. ``tcp/127.0.0.1:7447``."""


class ZenohMode(StrEnum):
    PEER = "peer"
    CLIENT = "client"
    ROUTER = "router"


class ZenohSettings(BaseModel):
    """How this process joins the Zenoh network."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: ZenohMode = Field(default=ZenohMode.PEER, description="peer, client or router")
    connect: tuple[str, ...] = Field(
        default=(), description="endpoints to connect to, e.g. 'tcp/192.168.1.10:7447'"
    )
    listen: tuple[str, ...] = Field(
        default=(), description="endpoints to listen on, e.g. 'tcp/0.0.0.0:7447'"
    )
    multicast_scouting: bool = Field(
        default=False, description="find peers by UDP multicast (off: explicit endpoints only)"
    )
    config_file: FilePath | None = Field(
        default=None, description="a Zenoh JSON5 config to start from (TLS, ACLs, ...)"
    )
    connect_timeout_s: float | None = Field(
        default=None, ge=0.0, le=3600.0,
        description="how long opening waits for a 'connect' endpoint to answer, s (a client "
        "started before its router); None: Zenoh's default (a client fails at once)",
    )
    lease_ms: int | None = Field(
        default=None, ge=500, le=600_000,
        description="the lease this process announces: silent this long, the others declare "
        "it gone, ms (None: Zenoh's 10 s)",
    )
    query_timeout_s: float = Field(
        default=2.0, gt=0.0, le=60.0, description="default deadline of a fetch (plan), s"
    )
    retry_s: tuple[float, float] = Field(
        default=(0.25, 1.0), description="after losing an endpoint, the first and the longest "
        "wait between attempts to reach it again, s, doubling (Zenoh's connect/retry; its "
        "default 1 s to 4 s brought clients back 4 s after a router restart, this 0.8 s: "
        "docs/faults.md)",
    )

    @field_validator("connect", "listen")
    @classmethod
    def _endpoints(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for endpoint in value:
            if _ENDPOINT.fullmatch(endpoint) is None:
                raise ValueError(
                    f"endpoint {endpoint!r} must look like 'tcp/<host>:<port>'"
                )
        return value

    @model_validator(mode="after")
    def _reachable(self) -> Self:
        if not 0.0 < self.retry_s[0] <= self.retry_s[1] <= 60.0:
            raise ValueError(f"retry_s {self.retry_s} must be (first, longest) with "
                             "0 < first <= longest <= 60 s")
        if self.multicast_scouting or self.config_file is not None:
            return self
        if self.mode is ZenohMode.CLIENT and not self.connect:
            raise ValueError("a client needs at least one router endpoint in 'connect'")
        if self.mode is ZenohMode.PEER and not (self.connect or self.listen):
            raise ValueError(
                "a peer without multicast scouting needs 'connect' or 'listen' endpoints"
            )
        if self.mode is ZenohMode.ROUTER and not self.listen:
            raise ValueError("a router needs at least one 'listen' endpoint")
        return self
