"""The other UAVs' states a companion flies on, at what the control law needs of each.

The law sums over the UAV's **graph neighbours** (the plan's communication graph, the
paper's N_i) and keeps its separation from **every** UAV. So (issue 11, traffic that grows
as N k instead of N^2):

- the graph neighbours' states at the control rate: one drained subscription per
  neighbour's own key ``<p>/uav/<j>/state``, declared from the plan and re-declared when
  the plan changes (:meth:`NeighbourFeed.follow`); before a plan, none;
- every other UAV from the ground service's swarm picture ``<p>/swarm`` (10 Hz,
  :mod:`gcs.picture`): one message per period whatever the swarm's size, each state with
  its own stamp.

:meth:`NeighbourFeed.states` merges the two, keeping per UAV the state with the newest
stamp; the daemon judges freshness exactly as before (``neighbour_stale_s``), so the
failsafes are unchanged: a graph neighbour whose direct states stop goes stale (its state in
the picture is at most as new, and goes stale as well when the UAV is silent), and a
follower with no fresh neighbour flies to its slot.

Without the ground service the picture goes with it. So while the ground is gone every
companion also puts its own state at a low rate on ``<p>/uav/<i>/beacon``
(:meth:`NeighbourFeed.beacon_due`, ``rates.beacon_hz``, the picture's 10 Hz) and every
companion takes in every beacon: the swarm makes its picture among itself, N (N - 1)
messages at 10 Hz, only while the ground is gone (nothing is put while it is there). The
ground-lost failsafe's flights (a relocation to a clear column, a return home) keep their
distance from every UAV with it, not only from the graph neighbours.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Mapping
from types import MappingProxyType

from infoswarm.domain.plan import Plan
from protocol.messages import SwarmPicture, UavState
from protocol.transport import DrainedSubscription, Qos, Transport

log = logging.getLogger(__name__)

DIRECT_RING = 64
"""States of one neighbour Zenoh keeps between two drains: 1.3 s at 50 Hz."""
PICTURE_RING = 16
"""Swarm pictures kept between two drains (1.6 s at 10 Hz); only the newest matters."""
BEACON_RING = 1024
"""Beacons kept between two drains: 0.4 s of 255 UAVs' at 10 Hz."""


class NeighbourFeed:
    """Direct subscriptions to the graph neighbours' states, the swarm picture and every
    UAV's beacon. One thread (the control loop) calls :meth:`follow`, :meth:`states`,
    :meth:`beacon_due` and :meth:`close`."""

    def __init__(self, transport: Transport, uav_id: int, beacon_hz: float = 10.0) -> None:
        self._transport = transport
        self._uav_id = uav_id
        self._beacon_period = 1.0 / beacon_hz if beacon_hz > 0 else math.inf  # 0: none
        self._beacon_next = -math.inf
        keys = transport.keys
        self._beacon_pub = transport.publisher(keys.beacon(uav_id), UavState, Qos.STREAM)
        self._beacons = transport.subscribe_drained(
            keys.all_beacons, UavState, capacity=BEACON_RING,
            rules=transport.rules(UavState, name=f"{transport.sender} beacons", shared=True))
        # both decoded once per process: a fleet host's companions take in the same ones
        self._picture = transport.subscribe_drained(
            transport.keys.swarm, SwarmPicture, capacity=PICTURE_RING,
            rules=transport.rules(SwarmPicture, name=f"{transport.sender} {transport.keys.swarm}",
                                  shared=True),
        )
        self._direct: dict[int, DrainedSubscription[UavState]] = {}
        # one set of rules for every neighbour's stream: a tick's states judged together
        self._rules = transport.rules(UavState, name=f"{transport.sender} neighbour states",
                                      shared=True)
        self._states: dict[int, UavState] = {}
        self.intake: Counter[str] = Counter()  # messages taken in: states, pictures

    @property
    def direct(self) -> frozenset[int]:
        """The UAVs whose states come directly (the graph neighbours of the plan)."""
        return frozenset(self._direct)

    def follow(self, plan: Plan | None) -> None:
        """Subscribe to the graph neighbours of this UAV in ``plan`` (none without a plan
        or a slot), undeclaring those no longer neighbours."""
        wanted: set[int] = set()
        slot = None if plan is None else plan.slot_of_uav(self._uav_id)
        if plan is not None and slot is not None:
            for j in plan.neighbours(slot.index):
                uav = plan.slots[j].uav_id
                if uav is not None and uav != self._uav_id:
                    wanted.add(uav)
        for uav in set(self._direct) - wanted:
            self._direct.pop(uav).close()
        keys = self._transport.keys
        for uav in sorted(wanted - set(self._direct)):
            self._direct[uav] = self._transport.subscribe_drained(
                keys.state(uav), UavState, capacity=DIRECT_RING, rules=self._rules
            )
        log.debug("neighbour states directly from %s", sorted(self._direct))

    def states(self) -> Mapping[int, UavState]:
        """The newest state of every other UAV heard (directly or in the picture), after
        taking in what arrived since the last call: of each neighbour's states and of the
        pictures only the newest is judged (``ReceiveRules.accept_newest``), so that a
        companion that fell behind does not pay more for each tick the further behind it is."""
        states, own = self._states, self._uav_id
        arrived = [a for sub in self._direct.values() for a in sub.take()]
        if arrived:
            before = self._rules.superseded
            newest = self._rules.accept_newest(arrived)
            for msg in newest:
                s = msg.body
                old = states.get(s.uav_id)
                if old is None or s.stamp >= old.stamp:
                    states[s.uav_id] = s
            if taken := len(newest) + self._rules.superseded - before:
                self.intake["states"] += taken
        pictures = self._picture.take()
        if pictures:
            picture_rules = self._picture.rules
            before = picture_rules.superseded
            newest_picture = picture_rules.accept_newest(pictures)
            if taken := len(newest_picture) + picture_rules.superseded - before:
                self.intake["pictures"] += taken
            for s in newest_picture[-1].body.states if newest_picture else ():
                if s.uav_id == own:
                    continue
                old = states.get(s.uav_id)
                if old is None or s.stamp > old.stamp:
                    states[s.uav_id] = s
        beacons = self._beacons.drain()
        if beacons:
            self.intake["beacons"] += len(beacons)
            for msg in beacons:
                s = msg.body
                old = states.get(s.uav_id)
                if s.uav_id != own and (old is None or s.stamp > old.stamp):
                    states[s.uav_id] = s
        return MappingProxyType(states)

    def beacon_due(self, state: UavState) -> None:
        """The ground is gone: put this UAV's ``state`` on its beacon, at ``beacon_hz``."""
        if state.stamp >= self._beacon_next and self._beacon_period < math.inf:
            self._beacon_next = state.stamp + self._beacon_period
            self._beacon_pub.put(state)

    @property
    def missed(self) -> int:
        """Neighbour states, pictures and beacons sent but never taken in
        (:attr:`protocol.receive.ReceiveRules.missed`)."""
        return self._rules.missed + self._picture.rules.missed + self._beacons.rules.missed

    @property
    def superseded(self) -> int:
        """Neighbour states and pictures taken in and not judged: a newer one of the same
        UAV (the same picture key) came with them (``ReceiveRules.accept_newest``)."""
        return self._rules.superseded + self._picture.rules.superseded

    def dropped(self) -> dict[str, int]:
        """Refused by the receive rules, per cause (``state.<cause>``, ``swarm.<cause>``,
        ``beacon.<cause>``)."""
        out: Counter[str] = Counter(
            {f"state.{cause.value}": n for cause, n in self._rules.dropped.items()})
        for cause, n in self._picture.rules.dropped.items():
            out[f"swarm.{cause.value}"] += n
        for cause, n in self._beacons.rules.dropped.items():
            out[f"beacon.{cause.value}"] += n
        return {k: n for k, n in out.items() if n}

    def close(self) -> None:
        for sub in self._direct.values():
            sub.close()
        self._direct.clear()
        self._picture.close()
        self._beacons.close()
        self._beacon_pub.close()
