"""The receive rules: what a received message must pass before anyone sees it.

:class:`ReceiveRules` is pure and clock-injected (no I/O, no Zenoh): given a key and the
bytes that arrived on it, it returns a :class:`Received` message or ``None``. A message is
dropped, in this order, when it is

``too_large``      longer than ``max_payload_bytes`` (checked before parsing anything),
``invalid``        on a key that is not this mission's, or not a valid envelope of the
                   expected body type (malformed, out of range, NaN, unknown field, ...),
``wrong_version``  a well-formed envelope of another schema version,
``wrong_sender``   sent by a sender that may not publish on this key (a UAV on another
                   UAV's key, anyone but the ground service on the plan), or with a body
                   whose ``uav_id`` is not the key's,
``future``         stamped more than ``max_future_s`` ahead of the receiver's clock,
``stale``          stamped more than ``max_age_s`` before it,
``implausible``    refused by the body type's own check (a :data:`BodyCheck` given to the
                   rules, e.g. :mod:`protocol.detection_rules`: a pixel outside the image);
                   such a check may also say ``future`` or ``stale`` of a time the body
                   carries (a detection's exposure time),
``replayed``       not newer (``seq`` not increasing) than the last message accepted on
                   the same key from the same sender and boot.

Every drop is counted per cause, and logged (WARNING) the first time its cause occurs.

Replay and restarts: the sequence number counts per *stream*, a (key, sender, boot)
triple, where ``boot`` is drawn at random each time a sender opens its session. A
restarted companion starts a new stream at seq 0 and is accepted at once, while a copy of
an old message is refused: within its stream by its seq, and once its stream is forgotten
by its age. A stream is forgotten only after ``max_age_s + max_future_s`` without news,
when any replay of it is stale anyway; at most ``max_streams`` are kept (least recently
heard forgotten first), which bounds the memory a flood of bogus boot ids can take.

Timestamps compare the sender's clock with the receiver's, both in *mission time*: the
router's clock as each process measures it from the stamps the router puts on every sample
(:mod:`protocol.clocks`), so computers whose clocks disagree by seconds agree on the wire.
Without a router, mission time is the local clock, and the fleet's clocks must agree to
well within ``max_future_s`` (NTP or GNSS time on every computer).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocol.clocks import MissionClock
from protocol.encoding import peek_schema_version
from protocol.errors import InvalidKeyError
from protocol.keys import MissionKeys, ParsedKey, sender_allowed
from protocol.messages import SCHEMA_VERSION, Envelope, Header

B = TypeVar("B", bound=BaseModel)
E = TypeVar("E", bound=BaseModel)

Clock = Callable[[], float]
"""Returns the current UNIX time in seconds (``time.time`` outside tests)."""

Arrival = tuple[str, bytes | bytearray, float | None]
"""What arrived: the key, the payload, and the router's stamp on the sample if any."""


_log = logging.getLogger(__name__)

_MAX_PARSED_KEYS = 4096  # a mission has ~5 keys per UAV; beyond this, parse every time


class DropCause(StrEnum):
    TOO_LARGE = "too_large"
    INVALID = "invalid"
    WRONG_VERSION = "wrong_version"
    WRONG_SENDER = "wrong_sender"
    FUTURE = "future"
    STALE = "stale"
    IMPLAUSIBLE = "implausible"
    REPLAYED = "replayed"


Verdict = tuple[DropCause, str]
"""Why a message is dropped: the cause it is counted under and a detail for the log."""

BodyCheck = Callable[[B, Header, float], Verdict | None]
"""A body type's own plausibility rule: given the body, its header and the receiver's
clock (UNIX s), ``None`` to accept or the verdict to drop. Pure and quick: it runs on every
message that passed the envelope, sender and time rules, before the replay check."""


class ReceiveSettings(BaseModel):
    """Limits of the receive rules. Defaults are the project's choices (docs/protocol.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_age_s: float = Field(
        default=1.0, gt=0.0, le=3600.0,
        description="older messages are stale, s (50 control periods at 50 Hz)",
    )
    max_future_s: float = Field(
        default=0.5, ge=0.0, le=60.0,
        description="tolerated clock skew of a sender ahead of the receiver, s",
    )
    max_payload_bytes: int = Field(
        default=256 * 1024, ge=1024, le=64 * 1024 * 1024,
        description="larger payloads are refused unparsed, bytes (a 64-slot plan is ~10 kB)",
    )
    max_streams: int = Field(
        default=1024, ge=1, le=1_000_000,
        description="(key, sender, boot) streams remembered for the replay check",
    )


@dataclass(frozen=True, slots=True)
class Received(Generic[B]):
    """A message that passed the rules, with where and when it arrived."""

    key: str
    header: Header
    body: B
    received_at: float
    """The receiver's clock when the message was accepted, UNIX seconds."""

    @property
    def age(self) -> float:
        """Seconds from sending to acceptance (sender's clock to receiver's)."""
        return self.received_at - self.header.stamp


class SharedDecodes:
    """Envelopes this process has decoded, by their exact bytes: for the receivers of one
    process that each take in the same message (a fleet host's companions: a neighbour's
    state reaches every companion of the host whose graph it is in, and the swarm picture
    reaches them all), so that it is parsed and validated once, not once per receiver.

    Only a successful decode is kept (a refused payload is parsed again by each receiver,
    which counts it); every other rule, the replay check included, still runs for each
    receiver. Kept envelopes are shared between receivers, so this is only for body types
    whose decoded values are immutable (frozen models of tuples, as ``UavState`` and
    ``SwarmPicture``). Bounded: when ``capacity`` envelopes are kept, they are all
    forgotten (the receivers of one message take it in within a few control periods, far
    fewer messages than that). Thread-safe. In a process with one receiver per message (a
    UAV's own daemon) it only adds a hash and a dictionary look-up to each message."""

    def __init__(self, capacity: int = 1024) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, not {capacity}")
        self.capacity = capacity
        self._kept: dict[tuple[type[BaseModel], bytes], BaseModel] = {}
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def decode(self, envelope_type: type[E], payload: bytes | bytearray) -> E:
        """``envelope_type.model_validate_json(payload)``, parsed once per distinct payload;
        raises its ``ValidationError`` (nothing kept)."""
        key = (envelope_type, bytes(payload))
        with self._lock:
            kept = self._kept.get(key)
            if kept is not None:
                self.hits += 1
                return kept  # type: ignore[return-value]
        decoded = envelope_type.model_validate_json(payload)
        with self._lock:
            self.misses += 1
            if len(self._kept) >= self.capacity:
                self._kept.clear()
            self._kept[key] = decoded
        return decoded


SHARED_DECODES = SharedDecodes()
"""The process's own: :meth:`protocol.transport.Transport.rules` with ``shared=True``."""


@dataclass(slots=True)
class _Stream:
    last_seq: int
    last_heard: float


class ReceiveRules(Generic[B]):
    """Decode, validate and filter the messages of one body type (thread-safe).

    ``name`` prefixes the log lines (e.g. ``"companion 3 target"``); ``check`` is the body
    type's own plausibility rule, if it has one (:data:`BodyCheck`); ``decodes``: envelopes
    decoded by the process's other receivers (:class:`SharedDecodes`), for an immutable
    body type that several receivers of the process take in.
    """

    def __init__(
        self,
        keys: MissionKeys,
        body_type: type[B],
        settings: ReceiveSettings | None = None,
        *,
        clock: Clock = time.time,
        name: str = "",
        logger: logging.Logger = _log,
        mission_clock: MissionClock | None = None,
        check: BodyCheck[B] | None = None,
        decodes: SharedDecodes | None = None,
    ) -> None:
        self.keys = keys
        self._decodes = decodes
        self._check = check
        self.body_type = body_type
        self.settings = settings or ReceiveSettings()
        self._envelope: type[Envelope[B]] = Envelope[body_type]  # type: ignore[valid-type]
        self._clock = clock
        self._mission = mission_clock  # fed the router's stamps (protocol.clocks)
        self._name = name or body_type.__name__
        self._logger = logger
        self._lock = threading.Lock()
        self._streams: OrderedDict[tuple[str, str, str], _Stream] = OrderedDict()
        self._dropped: dict[DropCause, int] = dict.fromkeys(DropCause, 0)
        self._parsed: dict[str, ParsedKey] = {}  # keys seen (a handful), parsed once
        self._allowed: dict[tuple[str, str], bool] = {}  # (key, sender): may it publish there
        self._names_uav = "uav_id" in body_type.model_fields  # the body says whose it is
        self._accepted = 0
        self._missed = 0
        self._superseded = 0

    # ---- counters ----------------------------------------------------------------------

    @property
    def accepted(self) -> int:
        return self._accepted

    @property
    def missed(self) -> int:
        """Messages a stream's sequence numbers say were sent between two it accepted, and
        that were not accepted: lost on the way (dropped by a sender's or a router's queue
        under congestion, or by a ring that was not drained in time), or refused here (and
        counted in :attr:`dropped` as well)."""
        return self._missed

    @property
    def superseded(self) -> int:
        """Messages :meth:`accept_newest` took in and did not judge: a newer one of the same
        key came with them."""
        return self._superseded

    @property
    def dropped(self) -> Mapping[DropCause, int]:
        """Drops so far, per cause (a copy; every cause present)."""
        with self._lock:
            return dict(self._dropped)

    @property
    def dropped_total(self) -> int:
        with self._lock:
            return sum(self._dropped.values())

    # ---- the rules ---------------------------------------------------------------------

    def accept(self, key: str, payload: bytes | bytearray,
               router_stamp: float | None = None) -> Received[B] | None:
        """The message on ``key`` if it passes every rule, else ``None`` (counted).
        ``router_stamp``: the router's clock on the sample, if it has one; it feeds the
        mission clock (:mod:`protocol.clocks`) before the message is judged by it."""
        got = self.accept_many(((key, payload, router_stamp),))
        return got[0] if got else None

    def accept_many(self, arrived: Sequence[Arrival]) -> list[Received[B]]:
        """The messages of ``arrived`` that pass every rule, in order (the others counted),
        each judged exactly as :meth:`accept` would, as taken in at one instant: the
        mission clock is fed once, with the newest router stamp (the smallest difference
        of the batch, which is all it keeps of the others), the receiver's clock is read
        once, and the replay check takes its lock once. A consumer that drains a ring per
        tick (the neighbours' states) pays these once per tick, not once per message."""
        return [r for r in self._accept(arrived, None) if r is not None]

    def accept_newest(self, arrived: Sequence[Arrival]) -> list[Received[B]]:
        """Of each key's messages in ``arrived`` (in arrival order), the newest that passes
        every rule, judged as :meth:`accept_many` does; the older ones are **superseded**:
        not judged (nor decoded), counted in :attr:`superseded`, and not in :attr:`missed`.
        If the newest is refused (counted), the one before it is judged, and so on. For a
        consumer that uses only the newest message of each key (a neighbour's state, the
        swarm picture, the target estimate): one that fell behind takes in one message per
        key, not its backlog, so that catching up does not cost more the further behind it
        is. One message per key, in the order the keys first arrived."""
        if len(arrived) <= 1:
            return self.accept_many(arrived)
        by_key: dict[str, list[Arrival]] = {}
        for a in arrived:
            by_key.setdefault(a[0], []).append(a)
        streams = list(by_key.values())
        newest = self._accept([s[-1] for s in streams], [len(s) - 1 for s in streams])
        out: list[Received[B]] = []
        judged = len(streams)
        for stream, got in zip(streams, newest, strict=True):
            older = len(stream) - 1
            while got is None and older > 0:  # the newest refused: the one before it
                older -= 1
                judged += 1
                got = self._accept([stream[older]], [older])[0]
            if got is not None:
                out.append(got)
        with self._lock:
            self._superseded += len(arrived) - judged
        return out

    def _accept(self, arrived: Sequence[Arrival],
                superseded: Sequence[int] | None) -> list[Received[B] | None]:
        """Each of ``arrived`` judged (None: refused, counted); ``superseded``: for each, how
        many messages of its key before it were not judged (not counted as missed)."""
        if not arrived:
            return []
        mission = self._mission
        if mission is not None:
            newest = max((s for _, _, s in arrived if s is not None), default=None)
            if newest is not None:
                mission.observe(newest)
        now = self._clock()
        results: list[Received[B] | None] = []
        drops: list[tuple[str, Verdict]] = []
        for key, payload, _ in arrived:
            verdict = self._judge(key, payload, now)
            if isinstance(verdict, Received):
                results.append(verdict)
            else:
                results.append(None)
                drops.append((key, verdict))
        with self._lock:
            if len(drops) < len(results):
                self._forget_old_streams(now)
                for i, received in enumerate(results):
                    if received is None:
                        continue
                    skipped = 0 if superseded is None else superseded[i]
                    if self._advance(received.key, received.header, now, skipped):
                        self._accepted += 1
                    else:
                        results[i] = None
                        drops.append((received.key, (
                            DropCause.REPLAYED,
                            f"seq {received.header.seq} from {received.header.sender}")))
            firsts = []
            for key, (cause, detail) in drops:
                self._dropped[cause] += 1
                if self._dropped[cause] == 1:
                    firsts.append((key, cause, detail))
        for key, cause, detail in firsts:
            self._logger.warning(
                "%s: dropped a message on %s: %s (%s); further %s drops are only counted",
                self._name, key, cause.value, detail, cause.value,
            )
        return results

    def _judge(self, key: str, payload: bytes | bytearray,
               now: float) -> Received[B] | Verdict:
        """Every rule but the replay check, at the receiver's clock ``now``."""
        settings = self.settings
        if len(payload) > settings.max_payload_bytes:
            return DropCause.TOO_LARGE, f"{len(payload)} bytes"
        where = self._parsed.get(key)
        if where is None:
            try:
                where = self.keys.parse(key)
            except InvalidKeyError as exc:
                return DropCause.INVALID, str(exc)
            if len(self._parsed) < _MAX_PARSED_KEYS:
                self._parsed[key] = where
        try:
            envelope = (self._envelope.model_validate_json(payload) if self._decodes is None
                        else self._decodes.decode(self._envelope, payload))
        except ValidationError as exc:
            version = peek_schema_version(payload)
            if version is not None and version != SCHEMA_VERSION:
                return DropCause.WRONG_VERSION, f"schema_version {version}"
            first = exc.errors()[0]
            return DropCause.INVALID, f"{_loc(first['loc'])}: {first['msg']}"
        header = envelope.header
        sender = header.sender
        allowed = self._allowed.get((key, sender))
        if allowed is None:  # a pure function of the two: decided once per pair
            allowed = sender_allowed(where, sender)
            if len(self._allowed) < _MAX_PARSED_KEYS:
                self._allowed[(key, sender)] = allowed
        problem = _sender_problem(where, sender, envelope.body, self._names_uav, allowed)
        if problem:
            return DropCause.WRONG_SENDER, problem
        if header.stamp - now > settings.max_future_s:
            return DropCause.FUTURE, f"{header.stamp - now:.3f} s ahead"
        if now - header.stamp > settings.max_age_s:
            return DropCause.STALE, f"{now - header.stamp:.3f} s old"
        if self._check is not None:
            verdict = self._check(envelope.body, header, now)
            if verdict is not None:
                return verdict
        return Received(key=key, header=header, body=envelope.body, received_at=now)

    def _forget_old_streams(self, now: float) -> None:
        """Forget the streams whose replays would be stale anyway (lock held)."""
        streams = self._streams
        horizon = self.settings.max_age_s + self.settings.max_future_s
        while streams:
            oldest = next(iter(streams.values()))
            if now - oldest.last_heard <= horizon:
                break
            streams.popitem(last=False)

    def _advance(self, key: str, header: Header, now: float, superseded: int = 0) -> bool:
        """Record ``header`` on its stream; False if it is not newer (lock held).
        ``superseded``: messages of its key taken in before it and not judged, which its
        sequence numbers skip without their having been lost."""
        streams = self._streams
        stream_id = (key, header.sender, header.boot)
        stream = streams.get(stream_id)
        if stream is not None:
            if header.seq <= stream.last_seq:
                return False
            self._missed += max(0, header.seq - stream.last_seq - 1 - superseded)
            stream.last_seq = header.seq
            stream.last_heard = now
            streams.move_to_end(stream_id)
            return True
        streams[stream_id] = _Stream(header.seq, now)
        while len(streams) > self.settings.max_streams:
            streams.popitem(last=False)
        return True


def _sender_problem(
    where: ParsedKey, sender: str, body: BaseModel, names_uav: bool, allowed: bool
) -> str:
    """Why ``sender`` may not say ``body`` on this key ('' if it may); ``allowed``: whether
    ``sender_allowed(where, sender)``; ``names_uav``: the body's type has a ``uav_id``, which
    must be the key's."""
    if not allowed:
        return f"{sender!r} may not publish on a {where.kind.value} key"
    if names_uav:
        body_uav = getattr(body, "uav_id", None)
        if body_uav != where.uav_id:
            return f"body uav_id {body_uav} on the key of UAV {where.uav_id}"
    return ""


def _loc(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "<message>"
