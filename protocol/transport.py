"""The thin layer over zenoh-python: the only module of the project that imports ``zenoh``.

A :class:`Transport` is one Zenoh session of one process (a companion, the ground service,
an operator command, the router), opened from :class:`ZenohSettings`:

- ``peer`` with explicit ``listen``/``connect`` endpoints: one machine, no router
  (``tcp/127.0.0.1:<port>``); multicast scouting is off unless asked for.
- ``client`` against a router (``connect = ["tcp/<ground>:7447"]``): a real fleet.
- ``router``: what ``infoswarm router`` runs on the ground station.

On it, typed publishers put an :class:`~protocol.messages.Envelope` (header filled in
here: sender, boot id, sequence, stamp) and subscribers hand only messages that passed the
receive rules (:mod:`protocol.receive`) to a sink, usually a channel of
:mod:`protocol.channels`; or, for a stream a periodic loop reads, keep the samples in a
ring inside Zenoh that the loop drains, judging them on its own thread
(:meth:`Transport.subscribe_drained`). The plan is also served as a queryable
(:class:`PlanServer`) and fetched with :meth:`Transport.fetch`. Liveliness tokens say who is up.

Zenoh's errors are translated once, here, into :class:`~protocol.errors.TransportError`.
Callbacks run on Zenoh's threads: they validate, hand over and return; an exception in a
sink is logged (once) and counted, never raised into Zenoh.
"""

from __future__ import annotations

import json
import logging
import secrets
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from types import TracebackType
from typing import Any, Generic, Self, TypeVar

import zenoh
from pydantic import BaseModel

from infoswarm.errors import ProtocolError
from protocol.clocks import MissionClock
from protocol.encoding import ENCODING
from protocol.envelopes import HeaderStream
from protocol.errors import InvalidKeyError, TransportError
from protocol.keys import KeyKind, MissionKeys, ParsedKey, check_sender, sender_allowed
from protocol.messages import BODY_OF_KIND, Envelope, PlanMessage
from protocol.receive import (
    SHARED_DECODES,
    Arrival,
    BodyCheck,
    Clock,
    Received,
    ReceiveRules,
    ReceiveSettings,
)
from protocol.zenoh_settings import ZenohSettings

B = TypeVar("B", bound=BaseModel)

_log = logging.getLogger(__name__)

DRAIN_CAPACITY_MAX = 65536
"""The largest ring a drained subscription may ask Zenoh for, samples."""

class Qos(StrEnum):
    """How a publisher's messages travel (all over Zenoh's reliable links).

    None ever blocks the sender on the network: under congestion Zenoh drops a message
    after waiting at most ``wait_before_drop`` (1 ms by default) for room in its queue,
    where ``BLOCK`` could stall a 50 Hz loop for up to ``wait_before_close`` (5 s). What
    is lost is recovered above: a state is replaced 20 ms later, a command is
    acknowledged (the ground service sees no ack and says so), the plan is fetched again.
    """

    STREAM = "stream"
    """States, status, the swarm picture: priority DATA, batched. Zenoh batches adaptively:
    a message waits only while its link is busy, and then goes with those queued behind
    it, so that a router forwarding a swarm's states to the ground sends a few large
    frames rather than 2400 small ones a second. Against ``express`` (each message on its
    own, as the states went before): the router 0.46x and the ground's receiving 0.65x the
    CPU, none of the 0.1 % of states dropped from full queues, the latency p99 +0.6-0.9 ms
    (48 UAVs, ``benchmarks/batching.py``)."""
    BULK = "bulk"
    """Detections: priority DATA_LOW, batched. Each carries its exposure's stamp, so a
    millisecond in a batch costs the fusion nothing, and on every queue of the way (the
    sender's, the router's) they yield to the states that the neighbours' controllers and
    failsafes run on."""
    CONTROL = "control"
    """Plan, commands, acks, the target estimate (every controller steers on it):
    priority INTERACTIVE_HIGH, its own queue ahead of the states."""


_QOS: dict[Qos, tuple[zenoh.Priority, bool]] = {  # priority, express
    Qos.CONTROL: (zenoh.Priority.INTERACTIVE_HIGH, False),
    Qos.STREAM: (zenoh.Priority.DATA, False),
    Qos.BULK: (zenoh.Priority.DATA_LOW, False),
}


class SessionState(StrEnum):
    OPEN = "open"
    CLOSED = "closed"


@contextmanager
def _zenoh_errors(operation: str) -> Iterator[None]:
    try:
        yield
    except zenoh.ZError as exc:
        raise TransportError(operation, str(exc)) from exc


def zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """The Zenoh config of ``settings`` (the config file, if any, then our keys on top)."""
    with _zenoh_errors("config"):
        config = (
            zenoh.Config.from_file(settings.config_file)
            if settings.config_file is not None
            else zenoh.Config()
        )
        config.insert_json5("mode", json.dumps(settings.mode.value))
        if settings.connect or settings.config_file is None:
            config.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
        if settings.listen or settings.config_file is None:
            config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
        config.insert_json5(
            "scouting/multicast/enabled", json.dumps(settings.multicast_scouting)
        )
        if settings.connect_timeout_s is not None:
            config.insert_json5(
                "connect/timeout_ms", json.dumps(round(settings.connect_timeout_s * 1000))
            )
        first, most = settings.retry_s
        config.insert_json5("connect/retry", json.dumps({
            "period_init_ms": round(first * 1000), "period_max_ms": round(most * 1000),
            "period_increase_factor": 2}))
        if settings.lease_ms is not None:
            config.insert_json5("transport/link/tx/lease", json.dumps(settings.lease_ms))
    return config


REFUSALS_LOG = "warn"
"""Zenoh's log filter that shows refused TLS handshakes (WARN, ``zenoh_link_tls``)."""
ACL_TRACE_LOG = "warn,zenoh::net::routing::interceptor::access_control=trace"
"""... and every access-control decision: Zenoh 1.10 logs denials at TRACE only, with a
line for every message (megabytes a minute for a fleet): for tests and investigations."""


def enable_zenoh_log(spec: str = REFUSALS_LOG) -> None:
    """Zenoh's own log to this process's stdout (``RUST_LOG``, if set, wins over ``spec``)."""
    zenoh.init_log_from_env_or(spec)


@dataclass(frozen=True)
class AliveChange:
    """A liveliness token appeared (``alive``) or went away (its session closed or died)."""

    key: str
    alive: bool
    where: ParsedKey | None
    """What the key is, or None if it is not one of the mission's liveliness keys."""


class _ClosedOnExit:
    """``with x:`` closes ``x`` at the end, even on an exception."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _Guard:
    """Runs a sink on Zenoh's thread; logs its first exception, counts them all."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.errors = 0
        self._lock = threading.Lock()

    def run(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except Exception:
            with self._lock:
                self.errors += 1
                first = self.errors == 1
            if first:
                _log.exception(
                    "%s: a message handler failed; further failures are counted", self.name
                )


class Transport(_ClosedOnExit):
    """One Zenoh session; a context manager (closing it undeclares everything on it)."""

    def __init__(
        self,
        session: zenoh.Session,
        settings: ZenohSettings,
        keys: MissionKeys,
        sender: str | None,
        receive: ReceiveSettings,
        clock: Clock,
    ) -> None:
        self._session = session
        self.settings = settings
        self.keys = keys
        self.sender = sender
        self.receive = receive
        self.boot = secrets.token_hex(8)
        """This session's boot id: a restarted process is a new stream to its receivers."""
        self._clock = MissionClock(clock)  # the router's clock, measured (protocol.clocks)
        self._state = SessionState.OPEN
        self._tokens: list[AliveToken] = []  # a dropped zenoh token is undeclared: keep them
        self._headers: dict[str, HeaderStream] = {}  # per key, shared by its publishers

    @classmethod
    def open(
        cls,
        settings: ZenohSettings,
        keys: MissionKeys,
        sender: str | None = None,
        *,
        receive: ReceiveSettings | None = None,
        clock: Clock = time.time,
    ) -> Transport:
        """Open a session. ``sender`` (``gcs``, ``operator``, ``uav/<id>``) is needed to
        publish; a router or a pure listener leaves it out."""
        if sender is not None:
            check_sender(sender)
        with _zenoh_errors("open"):
            session = zenoh.open(zenoh_config(settings))
        _log.info(
            "zenoh %s session %s open (listen %s, connect %s)",
            settings.mode.value, session.zid(), list(settings.listen), list(settings.connect),
        )
        return cls(session, settings, keys, sender, receive or ReceiveSettings(), clock)

    @property
    def clock(self) -> MissionClock:
        """Mission time: what this session stamps and judges messages by, UNIX seconds (the
        router's clock as measured here; this computer's clock without a router)."""
        return self._clock

    # ---- lifecycle ---------------------------------------------------------------------

    @property
    def state(self) -> SessionState:
        return self._state

    def close(self) -> None:
        """Close the session (idempotent)."""
        if self._state is SessionState.CLOSED:
            return
        self._state = SessionState.CLOSED
        self._tokens.clear()
        with _zenoh_errors("close"):
            self._session.close()  # type: ignore[no-untyped-call]

    def _require_open(self, operation: str) -> zenoh.Session:
        if self._state is SessionState.CLOSED:
            raise TransportError(operation, "the session is closed")
        return self._session

    # ---- who is there ------------------------------------------------------------------

    @property
    def zid(self) -> str:
        return str(self._session.zid())

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session is connected to."""
        with _zenoh_errors("info"):
            return [str(z) for z in self._require_open("info").info.peers_zid()]

    def routers(self) -> list[str]:
        """Zenoh ids of the routers this session is connected to (or knows, as a router)."""
        with _zenoh_errors("info"):
            return [str(z) for z in self._require_open("info").info.routers_zid()]

    # ---- publishing --------------------------------------------------------------------

    def publisher(self, key: str, body_type: type[B], qos: Qos = Qos.CONTROL) -> Publisher[B]:
        """A publisher of ``body_type`` on ``key``; refuses a key, type or sender that does
        not fit the key table (:mod:`protocol.keys`)."""
        where = self._check_key(key, body_type)
        if self.sender is None:
            raise ProtocolError("this transport was opened without a sender id: it cannot publish")
        if not sender_allowed(where, self.sender):
            raise ProtocolError(f"{self.sender!r} may not publish on {key!r}")
        session = self._require_open("declare publisher")
        priority, express = _QOS[qos]
        with _zenoh_errors("declare publisher"):
            zpub = session.declare_publisher(
                key,
                encoding=ENCODING,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=priority,
                express=express,
            )
        headers = self._headers.setdefault(
            key, HeaderStream(self.sender, self.boot, self._clock)
        )
        return Publisher(zpub, key, body_type, headers)

    def put_raw(self, key: str, payload: bytes) -> None:
        """Put bytes as they are on ``key``: for fault injection (fuzz tests, drills) only."""
        session = self._require_open("put")
        with _zenoh_errors("put"):
            session.put(key, payload, encoding=ENCODING)

    # ---- subscribing -------------------------------------------------------------------

    def rules(
        self, body_type: type[B], name: str = "", check: BodyCheck[B] | None = None,
        *, shared: bool = False,
    ) -> ReceiveRules[B]:
        """Receive rules for ``body_type`` with this transport's settings and clock, and the
        body's own ``check`` if it has one (:func:`protocol.detection_rules.detection_check`).
        ``shared``: decode through the process's :data:`~protocol.receive.SHARED_DECODES`,
        for an immutable body that several receivers of this process take in (the
        neighbour states and the swarm picture in a fleet host)."""
        return ReceiveRules(
            self.keys, body_type, self.receive, clock=self._clock, name=name, check=check,
            mission_clock=self._clock, decodes=SHARED_DECODES if shared else None,
        )

    def subscribe(
        self,
        key_expr: str,
        body_type: type[B],
        sink: Callable[[Received[B]], None],
        *,
        rules: ReceiveRules[B] | None = None,
    ) -> Subscription[B]:
        """Call ``sink`` (on Zenoh's thread: keep it short) with every message on
        ``key_expr`` that passes the receive rules."""
        self._check_key_expr(key_expr, body_type)
        rules = rules or self.rules(body_type, name=f"{self.sender or 'listener'} {key_expr}")
        guard = _Guard(f"subscriber {key_expr}")

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            received = rules.accept(str(sample.key_expr), sample.payload.to_bytes(),
                                    _router_stamp(sample))
            if received is not None:
                guard.run(lambda: sink(received))

        session = self._require_open("declare subscriber")
        with _zenoh_errors("declare subscriber"):
            zsub = session.declare_subscriber(key_expr, on_sample)
        return Subscription(zsub, key_expr, rules, guard)

    def subscribe_drained(
        self,
        key_expr: str,
        body_type: type[B],
        *,
        capacity: int = 256,
        remote_only: bool = False,
        rules: ReceiveRules[B] | None = None,
    ) -> DrainedSubscription[B]:
        """Keep what arrives on ``key_expr`` in a ring of ``capacity`` samples inside Zenoh,
        for the consumer to take with :meth:`DrainedSubscription.drain`, which applies the
        receive rules on the consumer's thread.

        No Python runs per sample on Zenoh's side (a callback subscription wakes a Python
        thread for every sample): for a stream a periodic loop reads anyway, such as the
        neighbours' states at the control rate. A full ring drops its oldest samples
        unjudged, so ``capacity`` must hold what arrives between two drains. With
        ``remote_only`` this session's own puts are not delivered (a UAV hearing
        ``uav/*/state`` without its own state)."""
        if not 1 <= capacity <= DRAIN_CAPACITY_MAX:
            raise ValueError(f"capacity {capacity} must be in 1..{DRAIN_CAPACITY_MAX}")
        self._check_key_expr(key_expr, body_type)
        rules = rules or self.rules(body_type, name=f"{self.sender or 'listener'} {key_expr}")
        session = self._require_open("declare subscriber")
        with _zenoh_errors("declare subscriber"):
            zsub = session.declare_subscriber(
                key_expr,
                zenoh.handlers.RingChannel(capacity),
                allowed_origin=zenoh.Locality.REMOTE if remote_only else None,
            )
        return DrainedSubscription(zsub, key_expr, rules, capacity)

    def fetch(
        self,
        key: str,
        body_type: type[B],
        timeout_s: float | None = None,
        *,
        rules: ReceiveRules[B] | None = None,
    ) -> Received[B] | None:
        """Query ``key`` (e.g. the plan) until a reply passes the receive rules or
        ``timeout_s`` (default ``query_timeout_s``) passes (``None``). Queries again while
        nobody answers: a queryable that was just declared takes a moment to be known."""
        session = self._require_open("get")
        rules = rules or self.rules(body_type, name=f"fetch {key}")
        if timeout_s is None:
            timeout_s = self.settings.query_timeout_s
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            with _zenoh_errors("get"):
                replies = session.get(key, timeout=left)
                for reply in replies:
                    sample = reply.ok
                    if sample is None:
                        continue
                    received = rules.accept(str(sample.key_expr), sample.payload.to_bytes(),
                                            _router_stamp(sample))
                    if received is not None:
                        return received
            time.sleep(min(0.02, max(0.0, deadline - time.monotonic())))

    def serve_plan(self, plan: PlanMessage | None = None) -> PlanServer:
        """Publish the plan on ``<p>/plan`` and answer queries for it (ground service)."""
        publisher = self.publisher(self.keys.plan, PlanMessage, Qos.CONTROL)
        server = PlanServer(publisher)
        session = self._require_open("declare queryable")
        guard = _Guard(f"plan queryable {self.keys.plan}")

        def on_query(query: zenoh.Query) -> None:
            guard.run(lambda: server._answer(query))

        with _zenoh_errors("declare queryable"):
            server._entity = session.declare_queryable(self.keys.plan, on_query)
        if plan is not None:
            server.set(plan)
        return server

    # ---- liveliness --------------------------------------------------------------------

    def declare_alive(self, key: str) -> AliveToken:
        """Declare this process alive on ``key`` until the token or the session is closed.

        The transport keeps the token: dropping the returned object does not end it."""
        where = self.keys.parse(key)
        if where.kind not in (KeyKind.ALIVE_GCS, KeyKind.ALIVE_UAV):
            raise InvalidKeyError(f"{key!r} is not a liveliness key")
        session = self._require_open("declare token")
        with _zenoh_errors("declare token"):
            token = AliveToken(session.liveliness().declare_token(key), key)
        self._tokens.append(token)
        return token

    def watch_alive(
        self,
        key_expr: str,
        sink: Callable[[AliveChange], None] | None = None,
        *,
        history: bool = True,
    ) -> AliveWatch:
        """Follow the liveliness tokens under ``key_expr``: ``watch.alive()`` is the set
        there now, and ``sink`` (on Zenoh's thread) hears each one appear or go. With
        ``history`` the tokens already there count (and are reported) first."""
        watch = AliveWatch(key_expr)

        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                where: ParsedKey | None = self.keys.parse(key)
            except InvalidKeyError:
                where = None
            change = AliveChange(key, sample.kind == zenoh.SampleKind.PUT, where)
            watch._apply(change)
            if sink is not None:
                watch._guard.run(lambda: sink(change))

        session = self._require_open("declare liveliness subscriber")
        with _zenoh_errors("declare liveliness subscriber"):
            watch._entity = session.liveliness().declare_subscriber(
                key_expr, on_sample, history=history
            )
        return watch

    # ---- helpers -----------------------------------------------------------------------

    def _check_key_expr(self, key_expr: str, body_type: type[BaseModel]) -> None:
        """Refuse a subscription whose keys carry another body (every message would be
        dropped as invalid). Single-chunk wildcards are checked as if they were a UAV id;
        expressions this cannot read (``**``, foreign keys) are left to the receive rules."""
        concrete = "/".join("0" if chunk == "*" else chunk for chunk in key_expr.split("/"))
        try:
            self._check_key(concrete, body_type)
        except InvalidKeyError:
            return

    def _check_key(self, key: str, body_type: type[BaseModel]) -> ParsedKey:
        where = self.keys.parse(key)
        expected = BODY_OF_KIND.get(where.kind)
        if expected is not body_type:
            wanted = expected.__name__ if expected else "no message"
            raise ProtocolError(f"{key!r} carries {wanted}, not {body_type.__name__}")
        return where


class _Declared(_ClosedOnExit):
    """A Zenoh entity that is undeclared by ``close`` or at the end of a ``with``."""

    _entity: Any

    def close(self) -> None:
        if self._entity is not None:
            entity, self._entity = self._entity, None
            with _zenoh_errors("undeclare"):
                entity.undeclare()


class Publisher(_Declared, Generic[B]):
    """Puts ``B`` bodies on one key, each in a fresh envelope."""

    def __init__(
        self, publisher: zenoh.Publisher, key: str, body_type: type[B], headers: HeaderStream
    ) -> None:
        self._entity = publisher
        self.key = key
        self._envelope: type[Envelope[B]] = Envelope[body_type]  # type: ignore[valid-type]
        self._headers, self._body_type = headers, body_type

    @property
    def matched(self) -> bool:
        """Whether a subscriber of this key is known now (anywhere on the network)."""
        entity = self._entity
        if entity is None:
            return False
        with _zenoh_errors("matching status"):
            status = entity.matching_status
        # zenoh 1.10 returns a MatchingStatus (always truthy; its stub says bool)
        return bool(getattr(status, "matching", status))

    def wait_matched(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscriber of this key to be known.

        A session that has just opened does not know the others' subscriptions yet: a
        one-shot sender (an operator's command) waits for this before its put, or the
        put may reach nobody."""
        deadline = time.monotonic() + timeout_s
        while not self.matched:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True

    def envelope(self, body: B) -> bytes:
        """The encoded envelope of ``body`` with the next header (for a query's answer)."""
        with self._headers.lock:
            return self._encode(body)

    def _encode(self, body: B) -> bytes:
        return self._headers.encode(self._envelope, body, self._body_type)  # type: ignore[arg-type]

    def put(self, body: B) -> None:
        """Send ``body``. Thread-safe; sequence numbers leave in order (a later seq never
        overtakes an earlier one here, which the receivers would refuse as replayed)."""
        with self._headers.lock:
            entity = self._entity
            if entity is None:
                raise TransportError("put", f"the publisher of {self.key} is closed")
            payload = self._encode(body)
            with _zenoh_errors("put"):
                entity.put(payload)


class Subscription(_Declared, Generic[B]):
    """A subscriber; ``rules`` holds its counts (accepted, dropped per cause)."""

    def __init__(
        self, subscriber: Any, key_expr: str, rules: ReceiveRules[B], guard: _Guard
    ) -> None:
        self._entity = subscriber
        self.key_expr = key_expr
        self.rules = rules
        self._guard = guard

    @property
    def sink_errors(self) -> int:
        """Exceptions raised by the sink (logged once, then counted)."""
        return self._guard.errors


def _router_stamp(sample: zenoh.Sample) -> float | None:
    """The hybrid-logical-clock stamp the router put on ``sample`` (UNIX s), if any."""
    ts = sample.timestamp
    return None if ts is None else ts.get_time_as_ntp64().as_secs_f64()  # us precision


class DrainedSubscription(_Declared, Generic[B]):
    """A subscriber whose samples wait in Zenoh's ring until :meth:`drain` takes them;
    ``rules`` holds its counts. One consumer thread drains it (and may :meth:`wait` for the
    first); another may :meth:`close` it meanwhile, which ends a wait."""

    def __init__(
        self, subscriber: Any, key_expr: str, rules: ReceiveRules[B], capacity: int
    ) -> None:
        self._entity = subscriber
        # the ring itself: read through it, the subscriber stays free to be undeclared by
        # another thread while this one waits or takes (PyO3 refuses a borrowed object)
        self._ring = subscriber.handler
        self.key_expr = key_expr
        self.rules = rules
        self.capacity = capacity
        self._ended = False

    def drain(self, waited: Sequence[Arrival] = ()) -> list[Received[B]]:
        """The messages that arrived since the last drain (after ``waited``, those
        :meth:`wait` returned) and pass the receive rules, in arrival order (the others are
        dropped and counted by ``rules``). Takes at most ``capacity`` samples, so a flood
        cannot keep the caller here; never blocks nor raises: once the session is closed,
        nothing more arrives (as with a callback)."""
        return self.rules.accept_many([*waited, *self.take()])

    def wait(self) -> Arrival | None:
        """Block until a sample arrives and return it, unjudged (for :meth:`drain`); None
        once the subscription or its session is closed. Zenoh's ring wakes this thread with
        the GIL released: a consumer that gathers a burst after its first message is woken
        once per burst, not once per message as a callback is."""
        put = zenoh.SampleKind.PUT
        while self._entity is not None and not self._ended:
            try:
                sample = self._ring.recv()
            except zenoh.ZError as exc:  # undeclared, or the session closed
                self._ended = True
                _log.info("subscriber %s ended: %s", self.key_expr, exc)
                return None
            if sample.kind == put:
                return (str(sample.key_expr), sample.payload.to_bytes(), _router_stamp(sample))
        return None

    def take(self) -> list[Arrival]:
        """What arrived since the last take, unjudged, in arrival order (at most
        ``capacity``): for a consumer that judges several subscriptions' samples together
        with one ``ReceiveRules.accept_many`` (:mod:`companion.neighbours`)."""
        if self._entity is None or self._ended:
            return []
        ring = self._ring
        put = zenoh.SampleKind.PUT
        out: list[Arrival] = []
        for _ in range(self.capacity):
            try:
                sample = ring.try_recv()
            except zenoh.ZError as exc:  # the session closed: its ring is gone
                self._ended = True
                _log.info("subscriber %s ended: %s", self.key_expr, exc)
                break
            if sample is None:
                break
            if sample.kind != put:
                continue
            out.append((str(sample.key_expr), sample.payload.to_bytes(), _router_stamp(sample)))
        return out


class AliveToken(_Declared):
    def __init__(self, token: zenoh.LivelinessToken, key: str) -> None:
        self._entity = token
        self.key = key


class AliveWatch(_Declared):
    """The liveliness tokens under one key expression, kept up to date (thread-safe)."""

    def __init__(self, key_expr: str) -> None:
        self._entity = None  # the liveliness subscriber, set by Transport.watch_alive
        self.key_expr = key_expr
        self._guard = _Guard(f"liveliness {key_expr}")
        self._lock = threading.Lock()
        self._alive: dict[str, AliveChange] = {}

    def _apply(self, change: AliveChange) -> None:
        with self._lock:
            if change.alive:
                self._alive[change.key] = change
            else:
                self._alive.pop(change.key, None)

    def alive(self) -> frozenset[str]:
        """The keys whose tokens are up now."""
        with self._lock:
            return frozenset(self._alive)

    def alive_uavs(self) -> frozenset[int]:
        """The UAV ids whose ``<p>/alive/uav/<id>`` tokens are up now."""
        with self._lock:
            return frozenset(
                c.where.uav_id for c in self._alive.values()
                if c.where is not None and c.where.kind is KeyKind.ALIVE_UAV
                and c.where.uav_id is not None
            )


class PlanServer(_Declared):
    """The current plan: published on every change, and the answer to every query."""

    def __init__(self, publisher: Publisher[PlanMessage]) -> None:
        self._publisher = publisher
        self._entity = None  # the queryable, set by Transport.serve_plan
        self._lock = threading.Lock()
        self._plan: PlanMessage | None = None

    @property
    def plan(self) -> PlanMessage | None:
        with self._lock:
            return self._plan

    def set(self, plan: PlanMessage) -> None:
        """Make ``plan`` current and publish it (under one lock: the last plan set is both
        the last published and the one queries get)."""
        with self._lock:
            self._plan = plan
            self._publisher.put(plan)

    def _answer(self, query: zenoh.Query) -> None:
        plan = self.plan
        if plan is None:
            query.reply_err(b"no plan yet")
            return
        query.reply(self._publisher.key, self._publisher.envelope(plan), encoding=ENCODING)

    def close(self) -> None:
        super().close()
        self._publisher.close()
