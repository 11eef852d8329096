"""Fuzzed Zenoh payloads on every key the companion hears: it lives on, it drops and counts
them, and its vehicle never gets a setpoint (or a command) derived from them.

The corpus is seeded: random bytes, random JSON, and genuine envelopes with one field
broken (a NaN, a huge number, a wrong type, a wrong version, a foreign sender, a future
or stale stamp, a replayed sequence number), put raw on each key.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel, ValidationError

from companion.frames import GeodeticOrigin, geodetic_to_enu
from companion.lifecycle import Phase
from companion.testing import (
    ORIGIN,
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    settle,
    still,
)
from infoswarm.domain.plan import Plan
from protocol.keys import GCS, uav_sender
from protocol.messages import (
    AckResult,
    Command,
    CommandKind,
    Envelope,
    PlanMessage,
    TargetEstimate,
    UavState,
    new_command_id,
)
from protocol.testing import wait_for
from protocol.transport import Publisher, Transport
from sim_bridge.mock import MockFleet

SEED = 20261212


@pytest.fixture
def fleet(fleets: FleetFactory) -> MockFleet:
    return fleets(2)


def _leaves(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    else:
        yield path


def _set(node: Any, path: tuple[Any, ...], value: Any) -> None:
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


BAD_VALUES: list[Any] = [
    float("nan"), float("inf"), -1e308, 1e308, 10**30, -1, "x", None, [], {}, True, "NaN",
]


def corpus(rng: random.Random, genuine: bytes, body_type: type[BaseModel], n: int) -> list[bytes]:
    """``n`` broken payloads derived from one genuine envelope (already sent, so that its
    sequence number is taken). A field mutation that leaves a valid message (a None where
    None is allowed) is not a broken payload: random bytes replace it."""
    envelope = Envelope[body_type]  # type: ignore[valid-type]

    def valid(payload: bytes) -> bool:
        try:
            envelope.model_validate_json(payload)
        except ValidationError:
            return False
        return True

    base = json.loads(genuine)
    paths = list(_leaves(base))
    out: list[bytes] = []
    for k in range(n):
        kind = k % 6
        if kind == 0:
            out.append(rng.randbytes(rng.randint(0, 300)))
        elif kind == 1:
            out.append(genuine[: rng.randint(0, len(genuine) - 1)])  # truncated
        elif kind == 2:
            out.append(json.dumps({"header": rng.random(), "body": [rng.random()]}).encode())
        else:
            msg = json.loads(genuine)
            path = rng.choice(paths)
            if kind == 3:
                _set(msg, path, rng.choice(BAD_VALUES))
            elif kind == 4:  # header attacks: version, sender, stamps, sequence
                choice = rng.randrange(5)
                h = msg["header"]
                if choice == 0:
                    h["schema_version"] = 2
                elif choice == 1:  # none of these may speak on any key the tests fuzz
                    h["sender"] = rng.choice(["uav/9", "gcs2", "uav/0", "ground"])
                elif choice == 2:
                    h["stamp"] = time.time() + 60.0
                elif choice == 3:
                    h["stamp"] = time.time() - 60.0
                else:
                    h["seq"] = 0  # replayed: the genuine stream is past it
            else:
                msg["body"]["extra_field"] = 1
            payload = json.dumps(msg, allow_nan=True).encode()
            out.append(rng.randbytes(50) if kind != 4 and valid(payload) else payload)
    return out


def fuzz(transport: Transport, key: str, pub: Publisher[Any], body: BaseModel,
         rng: random.Random, n: int) -> None:
    """Send the genuine message once, then ``n`` broken ones."""
    genuine = pub.envelope(body)
    transport.put_raw(key, genuine)
    for payload in corpus(rng, genuine, type(body), n):
        transport.put_raw(key, payload)


def genuine_envelopes(
    ground: Transport, uav: int, plan: Plan
) -> dict[str, tuple[Publisher[Any], Any]]:
    """A publisher and a valid body for every key the companion of ``uav`` hears."""
    k = ground.keys
    target = TargetEstimate(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                            stamp=time.time())
    # hold: harmless on the ground (refused: not flying), and the tests do not fuzz commands
    # in flight
    hold = Command(command_id=new_command_id(), kind=CommandKind.HOLD, uav_id=uav)
    hold_all = Command(command_id=new_command_id(), kind=CommandKind.HOLD)
    return {
        k.target: (ground.publisher(k.target, TargetEstimate), target),
        k.plan: (ground.publisher(k.plan, PlanMessage), PlanMessage(plan=plan, origin=ORIGIN)),
        k.command(uav): (ground.publisher(k.command(uav), Command), hold),
        k.command_all: (ground.publisher(k.command_all, Command), hold_all),
    }


def test_fuzz_on_the_ground_moves_nothing(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    c = RunningCompanion(companion_settings(0, fleet.base_port, network), network)
    companions.append(c)
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.READY, 10.0)
    ground = network.client(GCS)
    other = network.client(uav_sender(1))
    state = UavState(uav_id=1, position=(3.0, 0.0, 3.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                     stamp=time.time())
    other_pub = other.publisher(other.keys.state(1), UavState)
    # the link's own three stream requests (on the autopilot's first heartbeat) taken in by
    # the vehicle, which reads its links a quarter period before each step and at it
    assert fleet.wait_until(
        lambda f: f.link(0).counters().received.get("COMMAND_LONG", 0) >= 3, timeout=5.0)
    before = dict(fleet.link(0).counters().received)
    rng = random.Random(SEED)
    keys = genuine_envelopes(ground, 0, make_plan([(0.0, 0.0, 3.0), (3.0, 0.0, 3.0)], [0, 1]))
    for key, (pub, body) in keys.items():
        fuzz(ground, key, pub, body, rng, 120)
        pub.close()
    # UAV 1's states are heard once the plan is adopted and its key declared (a loaded
    # machine: a tick or two later): until a genuine one is taken in, the fuzz would not be
    wait_for(lambda: c.wire.intake().get("intake.states", 0) > 0, 10.0,
             every=lambda: other_pub.put(state.model_copy(update={"stamp": time.time()})))
    fuzz(other, other.keys.state(1), other_pub, state, rng, 120)
    # a well-formed command from a UAV, which may not command: refused by the receive rules
    rogue = Command(command_id=new_command_id(), kind=CommandKind.ARM, uav_id=0)
    rogue_bytes = json.loads(other_pub.envelope(state))
    rogue_bytes["body"] = rogue.model_dump(mode="json")
    other.put_raw(other.keys.command(0), json.dumps(rogue_bytes).encode())
    # every key dropped and counted its share
    wait_for(lambda: all(
        any(name.startswith(f"dropped.{key}.") for name in c.wire.dropped())
        for key in ("plan", "target", "state", "cmd", "cmd_all")), 5.0)
    time.sleep(0.5)
    assert c.alive and not c.errors
    assert c.daemon.lifecycle.phase is Phase.READY  # nothing armed it, nothing flew it
    after = fleet.link(0).counters().received
    for kind in ("SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG"):
        assert after.get(kind, 0) == before.get(kind, 0), kind
    assert not fleet.truth(0).armed
    dropped = c.wire.dropped()
    # some mutations stay valid (e.g. a yaw); a state or target estimate followed by a newer
    # one of its key in the same tick is superseded, not judged (ReceiveRules.accept_newest)
    superseded = c.wire.intake()["intake.superseded"]
    assert sum(dropped.values()) + superseded >= 5 * 120 * 0.9
    assert c.daemon.counters["commands"] == 2  # the two genuine holds, both refused
    assert c.daemon.counters["acks_refused"] == 2


def test_fuzz_in_flight_leaves_the_formation_alone(
    network: Network, fleet: MockFleet, companions: list[RunningCompanion]
) -> None:
    g = network.ground()
    plan = make_plan([(0.0, 0.0, 3.0)], [0])
    g.set_plan(plan)
    g.feed_target(still((0.0, 0.0, 0.0)))
    c = RunningCompanion(companion_settings(0, fleet.base_port, network), network)
    companions.append(c)
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.READY, 10.0)
    assert g.command(CommandKind.ARM, 0).result is AckResult.ACCEPTED
    wait_for(lambda: c.daemon.lifecycle.phase is Phase.ARMED, 5.0)
    assert g.command(CommandKind.START_FORMATION, 0).result is AckResult.ACCEPTED
    frame = GeodeticOrigin(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)

    def error() -> float:
        t = fleet.truth(0)
        p = geodetic_to_enu(t.lat, t.lon, t.alt, frame)
        return float(np.linalg.norm(np.subtract(p, [0.0, 0.0, 3.0])))

    settle(error, 0.1, 1.0, 20.0)
    rng = random.Random(SEED + 1)
    attacker = network.client(GCS)  # a second "ground" whose bytes are all broken
    keys = genuine_envelopes(attacker, 0, plan)  # genuine: the same plan and target
    worst = 0.0
    for _ in range(3):
        for key, (pub, body) in keys.items():
            if "cmd" in key:
                continue  # commands are the ground-test's; here the inputs of the law
            fuzz(attacker, key, pub, body, rng, 60)
            worst = max(worst, error())
    for pub, _ in keys.values():
        pub.close()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        worst = max(worst, error())
        time.sleep(0.02)
    assert worst < 0.3, worst  # the vehicle kept its slot about the genuine target
    assert fleet.truth(0).mode_name == "OFFBOARD" and c.alive and not c.errors
    assert c.daemon.counters["setpoints_refused"] == 0
