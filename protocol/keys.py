"""Key expressions: where each message lives under the mission's prefix.

All keys sit under one prefix per mission, ``<root>/<mission>`` (``swarm/<mission>`` by
default), so two missions on one Zenoh network never hear each other::

    <p>/plan                 PlanMessage      ground -> all (also a queryable)
    <p>/target               TargetEstimate   ground -> all
    <p>/cmd/<uav>            Command          ground or operator -> one UAV
    <p>/cmd/all              Command          ground or operator -> every UAV
    <p>/ack/<uav>            Ack              one UAV -> ground
    <p>/uav/<uav>/state      UavState         one UAV -> neighbours and ground (control rate)
    <p>/uav/<uav>/status     UavStatus        one UAV -> ground (1-2 Hz)
    <p>/uav/<uav>/detection  Detection        one UAV -> ground (each measurement of the target)
    <p>/uav/<uav>/beacon     UavState         one UAV -> every UAV, at a low rate, only while
                                              the ground service is gone (its swarm picture
                                              with it)
    <p>/alive/gcs            liveliness token of the ground service
    <p>/alive/uav/<uav>      liveliness token of a companion
    <p>/sim/truth            TargetEstimate   simulator -> ground (the simulated target's truth)
    <p>/track                TargetEstimate   an external tracker -> ground (its estimates)

A UAV id is an integer 0..255 (the range of a MAVLink system id), written in decimal
without leading zeros. A sender id is ``gcs``, ``operator`` or ``uav/<id>``; each key says
which senders may publish on it (:func:`sender_allowed`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum

from protocol.errors import InvalidKeyError

MAX_UAV_ID = 255
"""Largest UAV id: ids share the range of a MAVLink system id (0..255)."""

_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,31}")
_UAV_CHUNK = re.compile(r"0|[1-9][0-9]{0,2}")

GCS = "gcs"
OPERATOR = "operator"
SIM = "sim"
TRACKER = "tracker"

SENDER_PATTERN = r"^(gcs|operator|sim|tracker|uav/(0|[1-9][0-9]?|1[0-9]{2}|2[0-4][0-9]|25[0-5]))$"
"""Every valid sender id, as one regular expression (for the message schemas)."""
_SENDER = re.compile(SENDER_PATTERN)


class KeyKind(StrEnum):
    PLAN = "plan"
    TARGET = "target"
    COMMAND = "command"
    COMMAND_ALL = "command_all"
    ACK = "ack"
    STATE = "state"
    STATUS = "status"
    DETECTION = "detection"
    BEACON = "beacon"
    ALIVE_GCS = "alive_gcs"
    ALIVE_UAV = "alive_uav"
    SIM_TRUTH = "sim_truth"
    TRACK = "track"
    SWARM = "swarm"


def check_name(name: str, what: str = "mission name") -> str:
    """A mission name or prefix root: 1-32 of ``a-z 0-9 _ -``, starting with a letter or digit."""
    if not isinstance(name, str) or _NAME.fullmatch(name) is None:
        raise InvalidKeyError(
            f"{what} {name!r} must be 1-32 characters of a-z, 0-9, '_' or '-', "
            "starting with a letter or digit"
        )
    return name


def check_uav_id(uav_id: int) -> int:
    """A UAV id: an ``int`` in 0..255 (``bool`` refused)."""
    if isinstance(uav_id, bool) or not isinstance(uav_id, int) or not 0 <= uav_id <= MAX_UAV_ID:
        raise InvalidKeyError(f"UAV id {uav_id!r} must be an integer in 0..{MAX_UAV_ID}")
    return uav_id


def _parse_uav_chunk(chunk: str) -> int:
    if _UAV_CHUNK.fullmatch(chunk) is None:
        raise InvalidKeyError(f"{chunk!r} is not a UAV id (decimal 0..{MAX_UAV_ID})")
    return check_uav_id(int(chunk))


def uav_sender(uav_id: int) -> str:
    """The sender id of a companion: ``uav/<id>``."""
    return f"uav/{check_uav_id(uav_id)}"


def check_sender(sender: str) -> str:
    """``gcs``, ``operator``, ``sim``, ``tracker`` or ``uav/<id>``; else an error."""
    if isinstance(sender, str) and _SENDER.fullmatch(sender) is not None:
        return sender
    raise InvalidKeyError(
        f"sender {sender!r} must be 'gcs', 'operator', 'sim', 'tracker' or 'uav/<0..255>'"
    )


@dataclass(frozen=True)
class ParsedKey:
    """What a concrete key is: its kind and, for per-UAV keys, the UAV it belongs to."""

    kind: KeyKind
    uav_id: int | None = None


@dataclass(frozen=True)
class MissionKeys:
    """The key expressions of one mission. ``MissionKeys("m1").state(3)`` is
    ``swarm/m1/uav/3/state``."""

    mission: str
    root: str = "swarm"

    def __post_init__(self) -> None:
        check_name(self.mission)
        check_name(self.root, "key root")

    @property
    def prefix(self) -> str:
        return f"{self.root}/{self.mission}"

    # ---- concrete keys -----------------------------------------------------------------

    @property
    def plan(self) -> str:
        return f"{self.prefix}/plan"

    @property
    def target(self) -> str:
        return f"{self.prefix}/target"

    def command(self, uav_id: int) -> str:
        return f"{self.prefix}/cmd/{check_uav_id(uav_id)}"

    @property
    def command_all(self) -> str:
        return f"{self.prefix}/cmd/all"

    def ack(self, uav_id: int) -> str:
        return f"{self.prefix}/ack/{check_uav_id(uav_id)}"

    def state(self, uav_id: int) -> str:
        return f"{self.prefix}/uav/{check_uav_id(uav_id)}/state"

    def status(self, uav_id: int) -> str:
        return f"{self.prefix}/uav/{check_uav_id(uav_id)}/status"

    def detection(self, uav_id: int) -> str:
        return f"{self.prefix}/uav/{check_uav_id(uav_id)}/detection"

    def beacon(self, uav_id: int) -> str:
        """One UAV's state at a low rate while the ground is gone (companion.neighbours)."""
        return f"{self.prefix}/uav/{check_uav_id(uav_id)}/beacon"

    @property
    def alive_gcs(self) -> str:
        return f"{self.prefix}/alive/gcs"

    def alive_uav(self, uav_id: int) -> str:
        return f"{self.prefix}/alive/uav/{check_uav_id(uav_id)}"

    @property
    def sim_truth(self) -> str:
        return f"{self.prefix}/sim/truth"

    @property
    def track(self) -> str:
        return f"{self.prefix}/track"

    @property
    def swarm(self) -> str:
        """The ground service's low-rate picture of every UAV's state (separation keeping)."""
        return f"{self.prefix}/swarm"

    # ---- wildcards (for subscribers) ---------------------------------------------------

    @property
    def all_states(self) -> str:
        return f"{self.prefix}/uav/*/state"

    @property
    def all_beacons(self) -> str:
        return f"{self.prefix}/uav/*/beacon"

    @property
    def all_statuses(self) -> str:
        return f"{self.prefix}/uav/*/status"

    @property
    def all_detections(self) -> str:
        return f"{self.prefix}/uav/*/detection"

    @property
    def all_acks(self) -> str:
        return f"{self.prefix}/ack/*"

    @property
    def all_alive(self) -> str:
        return f"{self.prefix}/alive/**"

    @property
    def all_alive_uavs(self) -> str:
        return f"{self.prefix}/alive/uav/*"

    # ---- parsing -----------------------------------------------------------------------

    def parse(self, key: str) -> ParsedKey:
        """The kind (and UAV) of a concrete key of this mission; :class:`InvalidKeyError` if
        the key is not one of the table above."""
        head = self.prefix + "/"
        if not isinstance(key, str) or not key.startswith(head):
            raise InvalidKeyError(f"key {key!r} is not under {self.prefix!r}")
        parts = key[len(head):].split("/")
        match parts:
            case ["plan"]:
                return ParsedKey(KeyKind.PLAN)
            case ["target"]:
                return ParsedKey(KeyKind.TARGET)
            case ["cmd", "all"]:
                return ParsedKey(KeyKind.COMMAND_ALL)
            case ["cmd", uav]:
                return ParsedKey(KeyKind.COMMAND, _parse_uav_chunk(uav))
            case ["ack", uav]:
                return ParsedKey(KeyKind.ACK, _parse_uav_chunk(uav))
            case ["uav", uav, "state"]:
                return ParsedKey(KeyKind.STATE, _parse_uav_chunk(uav))
            case ["uav", uav, "status"]:
                return ParsedKey(KeyKind.STATUS, _parse_uav_chunk(uav))
            case ["uav", uav, "detection"]:
                return ParsedKey(KeyKind.DETECTION, _parse_uav_chunk(uav))
            case ["uav", uav, "beacon"]:
                return ParsedKey(KeyKind.BEACON, _parse_uav_chunk(uav))
            case ["alive", "gcs"]:
                return ParsedKey(KeyKind.ALIVE_GCS)
            case ["alive", "uav", uav]:
                return ParsedKey(KeyKind.ALIVE_UAV, _parse_uav_chunk(uav))
            case ["sim", "truth"]:
                return ParsedKey(KeyKind.SIM_TRUTH)
            case ["track"]:
                return ParsedKey(KeyKind.TRACK)
            case ["swarm"]:
                return ParsedKey(KeyKind.SWARM)
        raise InvalidKeyError(f"key {key!r} is not a key of mission {self.mission!r}")


def sender_allowed(key: ParsedKey, sender: str) -> bool:
    """Whether ``sender`` may publish on a key of this kind.

    A UAV speaks only on its own keys; the plan and the target come from the ground service;
    commands from the ground service or an operator's command line.
    """
    match key.kind:
        case KeyKind.COMMAND | KeyKind.COMMAND_ALL:
            return sender in (GCS, OPERATOR)
        case KeyKind.PLAN | KeyKind.TARGET | KeyKind.ALIVE_GCS | KeyKind.SWARM:
            return sender == GCS
        case KeyKind.SIM_TRUTH:
            return sender == SIM
        case KeyKind.TRACK:
            return sender == TRACKER
        case _:  # ack, state, status, detection, beacon, alive_uav: the UAV's own keys
            return key.uav_id is not None and sender == f"uav/{key.uav_id}"
