"""The console's settings and its address (``--web HOST:PORT``)."""

from __future__ import annotations

import ipaddress

from pydantic import BaseModel, ConfigDict, Field

from infoswarm.errors import FieldProblem, SettingsError


class ConsoleSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = Field(default="127.0.0.1", description="address to listen on (loopback: "
                      "reachable from this machine only)")
    port: int = Field(default=8470, ge=0, le=65535, description="TCP port (0: any free one)")
    push_hz: float = Field(
        default=10.0, ge=1.0, le=20.0,
        description="frames pushed to each browser per second (issue 13: 5-10 Hz)",
    )
    trail_s: float = Field(default=30.0, ge=0.0, le=600.0,
                           description="seconds of track drawn behind each UAV")
    command_wait_s: float = Field(
        default=5.0, gt=0.0, le=60.0,
        description="a console command is re-sent this long until every UAV answered "
        "(the ground service's ack_timeout_s default)",
    )
    token: str | None = Field(
        default=None, min_length=16, max_length=128,
        description="the operator's control token (None: a random one, printed at start)",
    )
    max_clients: int = Field(default=16, ge=1, le=256, description="browsers served at once")
    view_needs_token: bool | None = Field(
        default=None, description="the frames need the token too (None: when the console "
        "listens beyond loopback; issue 13: read-only viewing may be open on 127.0.0.1)",
    )

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_address(text: str, field: str = "--web") -> tuple[str, int]:
    """``HOST:PORT``, ``:PORT`` (loopback) or ``[v6]:PORT`` -> (host, port)."""
    host, sep, port_s = text.rpartition(":")
    if not sep:
        raise SettingsError([FieldProblem(field, text, "expected HOST:PORT, e.g. "
                                          "127.0.0.1:8470")])
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise SettingsError([FieldProblem(field, text, "the port must be 0..65535")])
    return host, port
