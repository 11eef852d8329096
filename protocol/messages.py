"""The messages on the wire: an envelope (a common header) around one body per key.

Every message is ``Envelope[Body]``: a :class:`Header` (schema version, sender, the
sender's boot id, a per-key sequence number, the send time) and a body. Bodies carry
their physical quantities with units and ranges in their fields; every float is finite
(``allow_inf_nan=False``), unknown fields are refused (``extra="forbid"``) and messages
are immutable. Frames are the mission's shared ENU frame (x east, y north, z up, metres,
origin the mission origin), as in :mod:`infoswarm.domain.plan`.

Which body lives on which key is :data:`BODY_OF_KIND` (see :mod:`protocol.keys`).
"""

from __future__ import annotations

import math
import uuid
from enum import StrEnum
from typing import Annotated, Generic, Literal, Self, TypeVar

from pydantic import BaseModel, ConfigDict, Field, model_validator

from infoswarm.domain.detection import Detection
from infoswarm.domain.plan import Plan, Sensor
from protocol.keys import MAX_UAV_ID, SENDER_PATTERN, KeyKind

SCHEMA_VERSION: Literal[1] = 1
"""Version of every message schema here; bumped on any incompatible change."""

MAX_SEQ = 2**63 - 1


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ---- quantities -----------------------------------------------------------------------

UavId = Annotated[int, Field(ge=0, le=MAX_UAV_ID, strict=True, description="UAV id, 0..255")]
UnixTime = Annotated[float, Field(ge=0.0, le=1e11, description="UNIX time, seconds")]
Metres = Annotated[float, Field(ge=-1e5, le=1e5, description="m; mission frame spans +-100 km")]
MetresPerSecond = Annotated[float, Field(ge=-100.0, le=100.0, description="m/s")]
SigmaMetres = Annotated[float, Field(ge=0.0, le=1e4, description="1-sigma, m")]
SigmaMetresPerSecond = Annotated[float, Field(ge=0.0, le=100.0, description="1-sigma, m/s")]

PositionEnu = tuple[Metres, Metres, Metres]
"""(east, north, up) in the mission frame, metres."""
VelocityEnu = tuple[MetresPerSecond, MetresPerSecond, MetresPerSecond]
"""(east, north, up), metres per second."""

SenderId = Annotated[str, Field(pattern=SENDER_PATTERN)]
"""``gcs``, ``operator`` or ``uav/<id>``, as :func:`protocol.keys.check_sender` says (the same
rule as a pattern, so that pydantic-core checks it without calling back into Python)."""

BootId = Annotated[str, Field(pattern=r"^[0-9a-f]{16}$")]
"""64 random bits in hex, drawn when a sender opens its session."""

MessageId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:-]{1,64}$")]


# ---- the envelope ---------------------------------------------------------------------


class Header(_Message):
    """What every message says about itself."""

    schema_version: Literal[1] = Field(description="required: a sender states its version")
    sender: SenderId
    boot: BootId = Field(description="the sender's session id; a restarted sender draws anew")
    seq: int = Field(ge=0, le=MAX_SEQ, description="per (key, sender, boot), increasing")
    stamp: UnixTime = Field(description="when the message was sent, UNIX seconds")


B = TypeVar("B", bound=BaseModel)


class Envelope(_Message, Generic[B]):
    """A header and a body: the unit that is encoded and sent."""

    header: Header
    body: B


# ---- bodies ---------------------------------------------------------------------------


class GeodeticOrigin(_Message):
    """The mission origin: the point the shared ENU frame is about (WGS84)."""

    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_m: float = Field(ge=-500.0, le=9000.0, description="height above the WGS84 ellipsoid")


class PlanMessage(_Message):
    """The formation to fly (:class:`infoswarm.domain.plan.Plan`), and the frame it is in."""

    plan: Plan
    origin: GeodeticOrigin | None = Field(
        default=None, description="mission origin of the ENU frame, if the ground sets it"
    )


class TargetEstimate(_Message):
    """The ground service's estimate of the target at ``stamp``; extrapolate with the velocity."""

    position: PositionEnu
    velocity: VelocityEnu
    position_sigma: tuple[SigmaMetres, SigmaMetres, SigmaMetres] = (0.0, 0.0, 0.0)
    velocity_sigma: tuple[
        SigmaMetresPerSecond, SigmaMetresPerSecond, SigmaMetresPerSecond
    ] = (0.0, 0.0, 0.0)
    stamp: UnixTime = Field(description="time the estimate is valid at, UNIX seconds")


class UavState(_Message):
    """Where one UAV is, at the control rate."""

    uav_id: UavId
    position: PositionEnu
    velocity: VelocityEnu
    yaw: float = Field(ge=-math.pi, le=math.pi, description="rad, ENU: 0 east, +pi/2 north")
    stamp: UnixTime = Field(description="time of the position fix, UNIX seconds")


class Lifecycle(StrEnum):
    """The companion's lifecycle states (issue 5, companion/)."""

    WAITING_FOR_LINK = "waiting_for_link"
    READY = "ready"
    ARMED = "armed"
    TAKING_OFF = "taking_off"
    IN_FORMATION = "in_formation"
    HOLDING = "holding"
    LANDING = "landing"
    LANDED = "landed"
    FAILSAFE = "failsafe"


class Failsafe(StrEnum):
    """Which failsafe is active (architecture.md, "Failsafes the companion must have")."""

    NONE = "none"
    TARGET_LOST = "target_lost"
    GCS_LOST = "gcs_lost"
    NEIGHBOUR_STALE = "neighbour_stale"
    LINK_LOST = "link_lost"
    PILOT_OVERRIDE = "pilot_override"


CounterName = Annotated[str, Field(pattern=r"^[a-z0-9_.]{1,48}$")]


class UavStatus(_Message):
    """One UAV's health, at 1-2 Hz."""

    uav_id: UavId
    sensor: Sensor | None = Field(default=None, description="what this UAV carries")
    lifecycle: Lifecycle
    mode: str = Field(max_length=32, description="the autopilot's flight mode, e.g. 'OFFBOARD'")
    armed: bool
    link_age_s: float | None = Field(
        ge=0.0, le=1e6, description="seconds since the autopilot was last heard; None: never"
    )
    failsafe: Failsafe = Failsafe.NONE
    plan_id: str | None = Field(default=None, max_length=64, description="plan being flown")
    clock_offset_s: float | None = Field(
        default=None, ge=-1e6, le=1e6,
        description="this computer's clock minus mission time (the router's, protocol.clocks), "
        "s; None: not measured (no router)",
    )
    counters: dict[CounterName, Annotated[int, Field(ge=0, le=MAX_SEQ)]] = Field(
        default_factory=dict, max_length=64, description="e.g. setpoints_sent, dropped.stale"
    )


class CommandKind(StrEnum):
    ARM = "arm"
    TAKEOFF = "takeoff"
    START_FORMATION = "start_formation"
    HOLD = "hold"
    LAND = "land"
    RETURN = "return"
    ABORT = "abort"


def new_command_id() -> str:
    """A fresh command id (random, 32 hex digits)."""
    return uuid.uuid4().hex


class Command(_Message):
    """A mission command to one UAV (``uav_id``) or to all (``uav_id=None``, on ``cmd/all``)."""

    command_id: MessageId
    kind: CommandKind
    uav_id: UavId | None = Field(default=None, description="None: every UAV")
    altitude_m: float | None = Field(
        default=None, gt=0.0, le=500.0, description="takeoff only: height above home, m"
    )
    plan_id: str | None = Field(
        default=None, max_length=64, description="start_formation only: the plan to fly"
    )

    @model_validator(mode="after")
    def _arguments_fit_kind(self) -> Self:
        if (self.kind is CommandKind.TAKEOFF) != (self.altitude_m is not None):
            raise ValueError("altitude_m is required for takeoff and only for takeoff")
        if self.plan_id is not None and self.kind is not CommandKind.START_FORMATION:
            raise ValueError("plan_id is only for start_formation")
        return self


class AckResult(StrEnum):
    ACCEPTED = "accepted"
    REFUSED = "refused"
    FAILED = "failed"


LAND_COLUMN_BLOCKED = "landing column blocked"
"""How a companion's refusal of a land or abort begins when it holds instead of landing onto
a UAV below it (``companion.control.column``): the ground tells the operator so."""

RETURN_COLUMN_BLOCKED = "return column blocked"
"""How a companion's refusal of a return begins when it holds instead of climbing into a UAV
above it (``companion.control.column``)."""


class Ack(_Message):
    """A UAV's answer to one command."""

    command_id: MessageId
    uav_id: UavId
    result: AckResult
    reason: str = Field(default="", max_length=200, description="why refused or failed")

    @model_validator(mode="after")
    def _reason_when_not_accepted(self) -> Self:
        if self.result is not AckResult.ACCEPTED and not self.reason:
            raise ValueError(f"a {self.result.value} ack must give its reason")
        return self


class SwarmPicture(_Message):
    """The newest state of every UAV the ground service hears, at a low rate (``swarm``).

    What a companion keeps its separation from when a UAV is not its graph neighbour (those
    it hears directly at the control rate): one message per period instead of every UAV's
    50 Hz states. Each state keeps its own stamp, so its freshness is judged as a direct
    one's; the ground service vouches for the states, having taken each in through its
    own receive rules."""

    states: tuple[UavState, ...] = Field(max_length=MAX_UAV_ID + 1)


Body = (PlanMessage | TargetEstimate | UavState | UavStatus | Command | Ack | Detection
        | SwarmPicture)

BODY_OF_KIND: dict[KeyKind, type[BaseModel]] = {
    KeyKind.PLAN: PlanMessage,
    KeyKind.TARGET: TargetEstimate,
    KeyKind.COMMAND: Command,
    KeyKind.COMMAND_ALL: Command,
    KeyKind.ACK: Ack,
    KeyKind.STATE: UavState,
    KeyKind.BEACON: UavState,
    KeyKind.STATUS: UavStatus,
    KeyKind.DETECTION: Detection,
    KeyKind.SIM_TRUTH: TargetEstimate,
    KeyKind.TRACK: TargetEstimate,
    KeyKind.SWARM: SwarmPicture,
}
"""The body type published on each kind of key (liveliness keys carry no message)."""
