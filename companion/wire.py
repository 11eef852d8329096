"""The companion's side of the mission's Zenoh keys, on :mod:`protocol.transport`.

What it hears (each message has passed the protocol's receive rules before it lands here,
so a malformed, stale, replayed or foreign message never reaches the daemon):

- ``<p>/plan`` (and the plan queryable, asked once at start): the newest plan;
- ``<p>/target``: the newest target estimate (:class:`NewestOf`);
- ``<p>/uav/<j>/state`` of each graph neighbour ``j`` in the plan, and the ground service's
  swarm picture ``<p>/swarm`` for the others (:mod:`companion.neighbours`,
  :meth:`MissionWire.neighbour_states`);
  these streams (20 estimates a second, 50 states of each graph neighbour, 10 pictures)
  wait in rings inside Zenoh until the control loop takes them in and judges them, on each
  tick: no Python thread is woken per message on Zenoh's side;
- ``<p>/cmd/<uav>`` and ``<p>/cmd/all``: every command, in order (a bounded queue);
- the ground service's liveliness token ``<p>/alive/gcs``.

What it says: its state (control rate) and status (1-2 Hz), both dropped rather than
queued under congestion (the next one follows), its acks (blocking rather than dropped),
and its own liveliness token ``<p>/alive/uav/<uav>`` (the protocol's key table).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from pydantic import BaseModel

from companion.neighbours import NeighbourFeed
from infoswarm.domain.plan import Plan
from infoswarm.errors import ProtocolError
from protocol.channels import BoundedQueue, LatestValue
from protocol.keys import KeyKind, uav_sender
from protocol.messages import Ack, Command, PlanMessage, TargetEstimate, UavState, UavStatus
from protocol.receive import Received
from protocol.transport import AliveChange, DrainedSubscription, Qos, Subscription, Transport

log = logging.getLogger(__name__)

B = TypeVar("B", bound=BaseModel)

COMMAND_QUEUE = 64
"""Commands waiting for the control loop; more than this in 20 ms is a flood."""
TARGET_RING = 256
"""Target estimates Zenoh keeps between two drains (13 s of a 20 Hz estimator): garbage
pushes a genuine estimate out unjudged only when more than this arrives in one tick."""


class NewestOf(Generic[B]):
    """The newest message of a drained subscription; each :meth:`get` takes in what arrived
    since the last, judging only the newest of it (``ReceiveRules.accept_newest``: the one
    before it if it is refused). One thread reads it."""

    def __init__(self, subscription: DrainedSubscription[B]) -> None:
        self._subscription = subscription
        self._newest: Received[B] | None = None

    def get(self) -> Received[B] | None:
        sub = self._subscription
        arrived = sub.rules.accept_newest(sub.take())
        if arrived:
            self._newest = arrived[-1]
        return self._newest


class MissionWire:
    """Subscriptions, publishers and the liveliness token of one companion."""

    def __init__(self, transport: Transport, uav_id: int, beacon_hz: float = 10.0) -> None:
        if transport.sender != uav_sender(uav_id):
            raise ValueError(f"the transport speaks as {transport.sender}, not UAV {uav_id}")
        self.transport = transport
        self.uav_id = uav_id
        keys = transport.keys
        self.plan: LatestValue[Received[PlanMessage]] = LatestValue()
        self.commands: BoundedQueue[Received[Command]] = BoundedQueue(COMMAND_QUEUE)
        self._ground_alive = threading.Event()
        own_state = keys.state(uav_id)
        self.neighbours = NeighbourFeed(transport, uav_id, beacon_hz)
        target = transport.subscribe_drained(keys.target, TargetEstimate, capacity=TARGET_RING)
        self.target = NewestOf(target)
        self._subs: dict[str, Subscription[Any] | DrainedSubscription[Any]] = {
            "plan": transport.subscribe(keys.plan, PlanMessage, self.plan.put),
            "target": target,
            "cmd": transport.subscribe(keys.command(uav_id), Command, self.commands.put),
            "cmd_all": transport.subscribe(keys.command_all, Command, self.commands.put),
        }
        self._state_pub = transport.publisher(own_state, UavState, Qos.STREAM)
        self._status_pub = transport.publisher(keys.status(uav_id), UavStatus, Qos.STREAM)
        self._ack_pub = transport.publisher(keys.ack(uav_id), Ack, Qos.CONTROL)
        self._watch = transport.watch_alive(keys.alive_gcs, self._on_alive)
        self._token = transport.declare_alive(keys.alive_uav(uav_id))
        self._closing = threading.Event()
        self._fetcher = threading.Thread(target=self._fetch_plan, name="plan fetch", daemon=True)
        self._fetcher.start()

    def _on_alive(self, change: AliveChange) -> None:
        if change.where is None or change.where.kind is not KeyKind.ALIVE_GCS:
            return
        if change.alive:
            self._ground_alive.set()
        else:
            self._ground_alive.clear()
        log.info("ground service %s", "up" if change.alive else "gone")

    # ---- what the daemon reads ----------------------------------------------------------

    @property
    def clock(self) -> Callable[[], float]:
        """Mission time, the clock every stamp on the wire is in (protocol.clocks)."""
        return self.transport.clock

    @property
    def ground_alive(self) -> bool:
        return self._ground_alive.is_set()

    def follow_plan(self, plan: Plan) -> None:
        """Hear the graph neighbours of ``plan`` directly (the control loop, on adoption)."""
        self.neighbours.follow(plan)

    def neighbour_states(self) -> Mapping[int, UavState]:
        """The newest state heard from every other UAV (by id), after taking in what
        arrived since the last call (each through the receive rules). One thread calls
        this: the control loop."""
        return self.neighbours.states()

    def intake(self) -> dict[str, int]:
        """Messages the neighbour feed took in so far (``intake.states``, ``.pictures``,
        ``.beacons``), those it missed (``intake.missed``: sent, never taken in), and the
        messages taken in but not judged because a newer one of the same key came with
        them (``intake.superseded``: the neighbours' states and pictures, and the target
        estimates; ``ReceiveRules.accept_newest``)."""
        target = self._subs["target"].rules.superseded
        return {**{f"intake.{k}": n for k, n in self.neighbours.intake.items()},
                "intake.missed": self.neighbours.missed,
                "intake.superseded": self.neighbours.superseded + target}

    def fetch_plan(self, timeout_s: float) -> bool:
        """Ask the plan queryable once; True if a plan is known now."""
        got = self.transport.fetch(self.transport.keys.plan, PlanMessage, timeout_s)
        if got is not None and self.plan.get() is None:
            self.plan.put(got)
        return self.plan.get() is not None

    def _fetch_plan(self) -> None:
        """Ask the queryable until a plan is known (a restarted companion gets it at once)."""
        while not self._closing.is_set() and self.plan.get() is None:
            try:
                self.fetch_plan(timeout_s=1.0)
            except ProtocolError as exc:  # the session closed under us
                log.debug("plan fetch ended: %s", exc)
                return

    def dropped(self) -> dict[str, int]:
        """Messages refused by the receive rules, per key kind and cause (non-zero only)."""
        out: dict[str, int] = {}
        for name, sub in self._subs.items():
            for cause, n in sub.rules.dropped.items():
                if n:
                    out[f"dropped.{name}.{cause.value}"] = n
        for name, n in self.neighbours.dropped().items():
            out[f"dropped.{name}"] = n
        return out

    # ---- what the daemon says -----------------------------------------------------------

    def publish_state(self, state: UavState, beacon: bool = False) -> None:
        """This UAV's state to its neighbours and the ground; ``beacon`` (the ground is
        gone): to every companion too, at a low rate (:meth:`NeighbourFeed.beacon_due`)."""
        self._state_pub.put(state)
        if beacon:
            self.neighbours.beacon_due(state)

    def publish_status(self, status: UavStatus) -> None:
        self._status_pub.put(status)

    def publish_ack(self, ack: Ack) -> None:
        self._ack_pub.put(ack)

    def close(self) -> None:
        """Undeclare everything (the transport itself is closed by its owner)."""
        self._closing.set()
        self._fetcher.join(timeout=3.0)
        for entity in (self._token, self._watch, self._state_pub, self._status_pub,
                       self._ack_pub, *self._subs.values()):
            entity.close()
        self.neighbours.close()
