"""companion.inputs.formation_neighbours against the two fresh_neighbours passes it replaced
(kept here as the oracle)."""

from __future__ import annotations

import random
from collections.abc import Collection, Mapping
from typing import TypeVar

from companion.inputs import formation_neighbours, planned_uavs
from companion.testing import make_plan
from protocol.messages import UavState

S = TypeVar("S")


def fresh_neighbours(
    now: float, stamped: Mapping[int, tuple[float, S]], wanted: Collection[int], stale_s: float,
) -> tuple[dict[int, S], tuple[int, ...]]:
    """The daemon's rule before: the wanted neighbours whose latest state (``stamped``: id
    -> (stamp, state)) is at most ``stale_s`` old, and the wanted ids left out (stale or
    never heard), ascending."""
    fresh: dict[int, S] = {}
    missing: list[int] = []
    for uav in sorted(wanted):
        entry = stamped.get(uav)
        if entry is not None and now - entry[0] <= stale_s:
            fresh[uav] = entry[1]
        else:
            missing.append(uav)
    return fresh, tuple(missing)


def test_the_oracle_on_fresh_stale_and_never_heard() -> None:
    stamped = {1: (9.7, "a"), 2: (9.5, "b"), 5: (9.0, "not wanted")}
    fresh, missing = fresh_neighbours(10.0, stamped, wanted=[3, 2, 1], stale_s=0.4)
    assert fresh == {1: "a"}
    assert missing == (2, 3)


def _oracle(plan, uav_id, states, now, stale_s):  # type: ignore[no-untyped-def]
    """The daemon's code before: planned and strangers separately, merged."""
    others = planned_uavs(plan, uav_id)
    stamped = {uav: (s.stamp, s) for uav, s in states.items()}
    fresh, missing = fresh_neighbours(now, stamped, others.keys(), stale_s)
    strangers, _ = fresh_neighbours(now, stamped, stamped.keys() - others.keys(), stale_s)
    return {**strangers, **fresh}, tuple(others[uav] for uav in missing)


def test_the_same_states_in_the_same_order_and_the_same_missing_slots() -> None:
    rng = random.Random(11)
    for _ in range(500):
        m = rng.randint(1, 8)
        ids = rng.sample(range(40), m)
        plan = make_plan([(6.0 * k, 0.0, 4.0) for k in range(m)], ids)
        own = rng.choice(ids)
        now, stale_s = 1000.0, 0.5
        heard = rng.sample(range(40), rng.randint(0, 12))  # planned or not, own or not
        states = {
            uav: UavState(uav_id=uav, position=(1.0 * uav, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                          yaw=0.0, stamp=now - rng.choice([0.0, 0.1, 0.5, 0.51, 3.0]))
            for uav in heard
        }
        got = formation_neighbours(plan, own, states, now, stale_s)
        want = _oracle(plan, own, states, now, stale_s)
        assert list(got[0].items()) == list(want[0].items())
        assert got[1] == want[1]
