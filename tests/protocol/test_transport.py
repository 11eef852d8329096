"""The transport over real Zenoh sessions on 127.0.0.1 (explicit endpoints, no scouting)."""

from __future__ import annotations

import random
import threading
import time

import pytest

from infoswarm.domain.plan import Plan
from protocol.channels import BoundedQueue, LatestByKey, LatestValue
from protocol.encoding import encode
from protocol.errors import InvalidKeyError, ProtocolError, TransportError
from protocol.keys import GCS, OPERATOR, KeyKind, MissionKeys, uav_sender
from protocol.messages import (
    Command,
    CommandKind,
    Envelope,
    Header,
    PlanMessage,
    TargetEstimate,
    UavState,
    UavStatus,
    new_command_id,
)
from protocol.receive import DropCause, Received
from protocol.testing import LoopbackNet, free_port, wait_for
from protocol.transport import AliveChange, Qos, Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

KEYS = MissionKeys("test")
Net = LoopbackNet


def make_plan(m: int = 3, plan_id: str = "p1") -> Plan:
    return Plan.model_validate(
        {
            "plan_id": plan_id,
            "created_unix": 1_765_000_000.0,
            "variant": "refined",
            "target": (0.0, 0.0, 10.0),
            "slots": [
                {"index": i, "sensor": "camera" if i % 2 else "lidar",
                 "offset": (6.0 * i - 6.0, 8.0, 3.0), "uav_id": i + 1}
                for i in range(m)
            ],
            "edges": [(i, i + 1) for i in range(m - 1)],
            "leader": 0,
            "figures": {"logdet_f": 20.5, "objective_j": 15.25, "gamma": 0.8,
                        "sinr_mean_db": 30.0, "sinr_min_db": 25.0, "sinr_floor_met": True},
        }
    )


def state(uav_id: int, x: float = 1.0) -> UavState:
    return UavState(uav_id=uav_id, position=(x, 2.0, 3.0), velocity=(0.5, 0.0, 0.0),
                    yaw=0.25, stamp=time.time())


def test_published_states_reach_a_subscriber_in_order(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(4))
    queue: BoundedQueue[Received[UavState]] = BoundedQueue(1000)
    sub = gcs.subscribe(KEYS.all_states, UavState, queue.put)
    pub = uav.publisher(KEYS.state(4), UavState, Qos.STREAM)
    wait_for(lambda: len(queue), every=lambda: pub.put(state(4, x=-1.0)))
    queue.drain()
    for i in range(49):
        pub.put(state(4, x=float(i)))
    got: list[Received[UavState]] = []
    wait_for(lambda: got.extend(queue.drain()) or (got and got[-1].body.position[0] == 49.0),
             every=lambda: pub.put(state(4, x=49.0)))  # the last, put until it arrives
    xs = [r.body.position[0] for r in got]
    assert xs == sorted(xs) and len(xs) >= 40
    assert got[-1].key == KEYS.state(4)
    assert got[-1].header.sender == "uav/4"
    assert got[-1].header.boot == uav.boot
    assert sub.rules.dropped_total == 0


def test_each_qos_goes_out_with_its_priority_and_batching(net: Net) -> None:
    """What a subscriber's sample says of how it travelled: detections (BULK) behind the
    states (STREAM) behind the plan and commands (CONTROL), none express (every class
    batched by Zenoh when its link is busy)."""
    import json

    import zenoh

    from protocol.transport import zenoh_config

    uav = net.listener(uav_sender(4))
    raw = zenoh.open(zenoh_config(ZenohSettings(mode=ZenohMode.PEER, connect=(net.endpoint,))))
    seen: dict[float, tuple[zenoh.Priority, bool]] = {}
    try:
        sub = raw.declare_subscriber(KEYS.state(4), lambda s: seen.setdefault(
            json.loads(s.payload.to_bytes())["body"]["position"][0], (s.priority, s.express)))
        pubs = {x: uav.publisher(KEYS.state(4), UavState, qos)
                for x, qos in ((1.0, Qos.CONTROL), (2.0, Qos.STREAM), (3.0, Qos.BULK))}
        wait_for(lambda: len(seen) == 3,
                 every=lambda: [p.put(state(4, x=x)) for x, p in pubs.items()])
        sub.undeclare()
    finally:
        raw.close()
    assert seen == {1.0: (zenoh.Priority.INTERACTIVE_HIGH, False),
                    2.0: (zenoh.Priority.DATA, False),
                    3.0: (zenoh.Priority.DATA_LOW, False)}


def test_latest_value_keeps_only_the_newest_target(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(2))
    latest: LatestValue[Received[TargetEstimate]] = LatestValue()
    uav.subscribe(KEYS.target, TargetEstimate, latest.put)
    pub = gcs.publisher(KEYS.target, TargetEstimate)

    def estimate(x: float) -> TargetEstimate:
        return TargetEstimate(position=(x, 0.0, 10.0), velocity=(0.58, 0.0, 0.0),
                              stamp=time.time())

    wait_for(latest.get, every=lambda: pub.put(estimate(0.0)))
    for i in range(1, 20):
        pub.put(estimate(float(i)))
    newest = wait_for(lambda: (r := latest.get()) is not None and r.body.position[0] == 20.0
                      and r, every=lambda: pub.put(estimate(20.0)))
    assert newest.body.velocity == (0.58, 0.0, 0.0)


def test_neighbour_states_are_kept_per_key(net: Net) -> None:
    hub = net.listener(uav_sender(1))
    others = [net.connector(uav_sender(i)) for i in (2, 3)]
    latest: LatestByKey[Received[UavState]] = LatestByKey()
    hub.subscribe(KEYS.all_states, UavState, lambda r: latest.put(r.key, r))
    pubs = [t.publisher(KEYS.state(i), UavState, Qos.STREAM) for t, i in zip(others, (2, 3),
                                                                              strict=True)]

    def put_all() -> None:
        for p, i in zip(pubs, (2, 3), strict=True):
            p.put(state(i, x=10.0 * i))

    snap = wait_for(lambda: len(s := latest.snapshot()) == 2 and s, every=put_all)
    assert {r.body.uav_id for r in snap.values()} == {2, 3}
    assert snap[KEYS.state(3)].body.position[0] == 30.0


def test_a_drained_subscription_judges_on_drain_and_hears_only_the_others(net: Net) -> None:
    hub = net.listener(uav_sender(1))
    other = net.connector(uav_sender(2))
    sub = hub.subscribe_drained(KEYS.all_states, UavState, capacity=64, remote_only=True)
    own = hub.publisher(KEYS.state(1), UavState, Qos.STREAM)
    pub = other.publisher(KEYS.state(2), UavState, Qos.STREAM)
    got: list[Received[UavState]] = []

    def put_both() -> None:
        own.put(state(1))
        pub.put(state(2, x=-1.0))

    wait_for(lambda: got.extend(sub.drain()) or got, every=put_both)
    assert sub.rules.dropped_total == 0
    for i in range(10):
        own.put(state(1))
        other.put_raw(KEYS.state(2), b"not json")
        pub.put(state(2, x=float(i)))
    wait_for(lambda: got.extend(sub.drain()) or got[-1].body.position[0] == 9.0)
    assert {r.header.sender for r in got} == {"uav/2"}  # its own states never came back
    xs = [r.body.position[0] for r in got if r.body.position[0] >= 0.0]
    assert xs == [float(i) for i in range(10)]  # 20 samples in a ring of 64: none lost
    assert sub.rules.dropped[DropCause.INVALID] == 10  # judged and counted on drain
    assert sub.rules.accepted == len(got)
    hub.close()
    assert sub.drain() == []  # a closed session: nothing more, and no error


def test_a_full_ring_keeps_only_the_newest_samples(net: Net) -> None:
    hub = net.listener(uav_sender(1))
    other = net.connector(uav_sender(2))
    capacity, count = 4, 12
    sub = hub.subscribe_drained(KEYS.state(2), UavState, capacity=capacity)
    seen: LatestValue[Received[UavState]] = LatestValue()
    hub.subscribe(KEYS.state(2), UavState, seen.put)  # says when the last one has arrived
    pub = other.publisher(KEYS.state(2), UavState, Qos.STREAM)
    wait_for(lambda: seen.get() and sub.drain(), every=lambda: pub.put(state(2, x=-1.0)))
    for i in range(count):
        pub.put(state(2, x=float(i)))
    wait_for(lambda: (r := seen.get()) is not None and r.body.position[0] == count - 1)
    # the ring holds the newest `capacity` samples: those before the last (or up to it)
    got = sub.drain()
    assert 1 <= len(got) <= capacity
    if got[-1].body.position[0] < count - 1:  # drained just before the last one landed
        got += wait_for(sub.drain)
    xs = [r.body.position[0] for r in got]
    assert xs == [float(x) for x in range(count - len(xs), count)]  # in order, up to the last
    assert len(xs) <= capacity + 1  # the oldest were dropped
    with pytest.raises(ValueError, match="capacity"):
        hub.subscribe_drained(KEYS.state(2), UavState, capacity=0)


def test_plan_is_answered_as_a_queryable(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(1))
    assert uav.fetch(KEYS.plan, PlanMessage, timeout_s=0.2) is None  # nobody serves it yet
    plan = make_plan(3)
    with gcs.serve_plan(PlanMessage(plan=plan)) as server:
        got = uav.fetch(KEYS.plan, PlanMessage, timeout_s=5.0)
        assert got is not None
        assert got.body.plan == plan
        assert got.header.sender == GCS
        newer = make_plan(4, plan_id="p2")
        server.set(PlanMessage(plan=newer))
        again = uav.fetch(KEYS.plan, PlanMessage, timeout_s=5.0)
        assert again is not None and again.body.plan.plan_id == "p2"
        assert again.header.seq > got.header.seq  # fresh envelope per answer


def test_plan_server_without_a_plan_times_out(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(1))
    with gcs.serve_plan():
        t0 = time.monotonic()
        assert uav.fetch(KEYS.plan, PlanMessage, timeout_s=0.3) is None
        assert 0.25 <= time.monotonic() - t0 < 2.0


def test_liveliness_join_and_leave_when_a_session_closes(net: Net) -> None:
    gcs = net.listener(GCS)
    events: BoundedQueue[AliveChange] = BoundedQueue()
    watch = gcs.watch_alive(KEYS.all_alive_uavs, events.put)
    uav = net.connector(uav_sender(7))
    uav.declare_alive(KEYS.alive_uav(7))
    other = net.connector(uav_sender(8))
    other.declare_alive(KEYS.alive_uav(8))
    wait_for(lambda: watch.alive_uavs() == {7, 8})
    joined = [events.get(timeout=5.0) for _ in range(2)]
    assert all(j is not None and j.alive for j in joined)
    assert {(j.where.kind, j.where.uav_id) for j in joined if j and j.where} == {
        (KeyKind.ALIVE_UAV, 7), (KeyKind.ALIVE_UAV, 8)}
    uav.close()
    left = events.get(timeout=5.0)
    assert left is not None and not left.alive and left.key == KEYS.alive_uav(7)
    assert watch.alive() == {KEYS.alive_uav(8)} and watch.alive_uavs() == {8}


def test_liveliness_history_reports_tokens_already_there(net: Net) -> None:
    gcs = net.listener(GCS)
    gcs.declare_alive(KEYS.alive_gcs)
    uav = net.connector(uav_sender(1))
    events: BoundedQueue[AliveChange] = BoundedQueue()
    uav.watch_alive(KEYS.alive_gcs, events.put, history=True)
    first = events.get(timeout=5.0)
    assert first is not None and first.alive and first.key == KEYS.alive_gcs


def test_a_router_relays_between_two_clients(net: Net) -> None:
    net.listener(None, mode=ZenohMode.ROUTER)
    gcs = net.connector(GCS, mode=ZenohMode.CLIENT)
    uav = net.connector(uav_sender(5), mode=ZenohMode.CLIENT)
    assert gcs.routers() and not gcs.peers()  # a client talks to the router only
    commands: BoundedQueue[Received[Command]] = BoundedQueue()
    uav.subscribe(KEYS.command(5), Command, commands.put)
    pub = gcs.publisher(KEYS.command(5), Command)
    hold = Command(command_id=new_command_id(), kind=CommandKind.HOLD, uav_id=5)
    got = wait_for(lambda: commands.get(), every=lambda: pub.put(hold))
    assert got.body.command_id == hold.command_id
    with gcs.serve_plan(PlanMessage(plan=make_plan(2))):
        plan = uav.fetch(KEYS.plan, PlanMessage, timeout_s=5.0)
        assert plan is not None and plan.body.plan.size == 2


def test_fuzzed_payloads_are_dropped_counted_and_never_delivered(net: Net) -> None:
    uav = net.listener(uav_sender(1))
    attacker = net.connector(GCS)
    delivered: BoundedQueue[Received[UavState]] = BoundedQueue(10_000)
    sub = uav.subscribe(KEYS.all_states, UavState, delivered.put)
    rng = random.Random(5)
    valid = encode(Envelope[UavState](
        header=Header(schema_version=1, sender="uav/2", boot="0123456789abcdef", seq=1,
                      stamp=time.time()),
        body=state(2)))
    bad: list[bytes] = [b"", b"{}", b"null", b"\xff\xfe", valid[:-1],
                        valid.replace(b'"uav/2"', b'"uav/3"'),  # wrong sender for the key
                        valid.replace(b"2.0,3.0]", b"2.0,NaN]")]
    for _ in range(200):
        n = rng.randrange(1, 300)
        bad.append(bytes(rng.randrange(256) for _ in range(n)))
        mutated = bytearray(valid)
        for _ in range(rng.randrange(1, 4)):
            mutated[rng.randrange(len(mutated))] = rng.randrange(256)
        bad.append(bytes(mutated))
    # a probe after the fuzz: once it arrives, everything before it has been judged
    probe = Envelope[UavState](
        header=Header(schema_version=1, sender="uav/2", boot="fedcba9876543210", seq=0,
                      stamp=time.time()),
        body=state(2, x=42.0))
    wait_for(lambda: sub.rules.dropped_total,
             every=lambda: attacker.put_raw(KEYS.state(2), b"not json"))
    for payload in bad:
        attacker.put_raw(KEYS.state(2), payload)
    accepted: list[Received[UavState]] = []

    def probe_arrived() -> bool:
        accepted.extend(delivered.drain())
        return any(r.header.boot == probe.header.boot for r in accepted)

    # the probe is put again until it arrives (a copy is refused as replayed, not delivered)
    wait_for(probe_arrived, every=lambda: attacker.put_raw(KEYS.state(2), encode(probe)))
    # nothing but intact messages from uav/2 on its own key gets through
    for r in accepted:
        assert r.header.sender == "uav/2" and r.body.uav_id == 2
    assert accepted[-1].body.position[0] == 42.0  # the probe, last: nothing after it
    dropped = sub.rules.dropped
    assert dropped[DropCause.INVALID] > 100
    assert dropped[DropCause.WRONG_SENDER] >= 1
    assert sub.rules.accepted == len(accepted)


def test_sink_errors_are_counted_not_raised(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(3))

    def broken(_: Received[UavState]) -> None:
        raise RuntimeError("consumer bug")

    sub = gcs.subscribe(KEYS.state(3), UavState, broken)
    pub = uav.publisher(KEYS.state(3), UavState, Qos.STREAM)
    wait_for(lambda: sub.sink_errors >= 3, every=lambda: pub.put(state(3)))
    assert sub.rules.accepted >= 3


def test_publishers_refuse_what_the_key_table_forbids(net: Net) -> None:
    uav = net.listener(uav_sender(1))
    with pytest.raises(ProtocolError, match="may not publish"):
        uav.publisher(KEYS.state(2), UavState)
    with pytest.raises(ProtocolError, match="carries UavState"):
        uav.publisher(KEYS.state(1), TargetEstimate)
    with pytest.raises(InvalidKeyError):
        uav.publisher("swarm/other/uav/1/state", UavState)
    with pytest.raises(ProtocolError, match="carries UavState, not UavStatus"):
        uav.subscribe(KEYS.all_states, UavStatus, lambda r: None)
    with pytest.raises(ProtocolError, match="carries no message"):
        uav.subscribe(KEYS.all_alive_uavs, UavState, lambda r: None)
    uav.subscribe(KEYS.prefix + "/**", UavState, lambda r: None)  # unreadable: left to rules
    listener = net.connector(None)
    with pytest.raises(ProtocolError, match="without a sender"):
        listener.publisher(KEYS.state(1), UavState)


def test_a_closed_transport_refuses_to_work(net: Net) -> None:
    uav = net.listener(uav_sender(1))
    pub = uav.publisher(KEYS.state(1), UavState)
    uav.close()
    uav.close()  # idempotent
    with pytest.raises(TransportError, match="closed"):
        uav.publisher(KEYS.state(1), UavState)
    with pytest.raises(TransportError, match="put failed"):
        pub.put(state(1))


def test_open_failure_is_a_transport_error() -> None:
    # a client with no router to reach fails to open, as Zenoh's error translated once
    settings = ZenohSettings(mode=ZenohMode.CLIENT,
                             connect=(f"tcp/127.0.0.1:{free_port()}",))
    with pytest.raises(TransportError, match="open failed"):
        Transport.open(settings, KEYS, GCS)


def test_a_client_waits_for_a_late_router_and_survives_its_restart(net: Net) -> None:
    router_settings = ZenohSettings(mode=ZenohMode.ROUTER, listen=(net.endpoint,))
    routers: list[Transport] = []
    timer = threading.Timer(0.3, lambda: routers.append(net.open(router_settings, None)))
    timer.start()
    try:
        late = ZenohSettings(mode=ZenohMode.CLIENT, connect=(net.endpoint,),
                             connect_timeout_s=10.0)
        uav = net.open(late, uav_sender(1))  # blocks until the router is up
    finally:
        timer.join()
    assert uav.routers()
    latest: LatestValue[Received[TargetEstimate]] = LatestValue()
    uav.subscribe(KEYS.target, TargetEstimate, latest.put)

    def target_flows_from_a_new_ground_client() -> None:
        gcs = net.connector(GCS, mode=ZenohMode.CLIENT)
        pub = gcs.publisher(KEYS.target, TargetEstimate)
        version = latest.version
        estimate = TargetEstimate(position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0),
                                  stamp=time.time())
        wait_for(lambda: latest.version > version, timeout=10.0,
                 every=lambda: pub.put(estimate.model_copy(update={"stamp": time.time()})))
        gcs.close()

    target_flows_from_a_new_ground_client()
    routers[0].close()  # the ground station's router restarts ...
    net.open(router_settings, None)
    target_flows_from_a_new_ground_client()  # ... and the client's subscription still works


def test_a_client_is_back_within_a_second_of_its_routers_restart(net: Net) -> None:
    """The retry periods (retry_s, 0.25 s doubling to 1 s) bring a client back to a router
    that was down for 3 s within about 1 s of its restart (Zenoh's own 1 s to 4 s: 4 s);
    the fault matrix's router row."""
    assert ZenohSettings(mode=ZenohMode.CLIENT, connect=(net.endpoint,)).retry_s == (0.25, 1.0)
    with pytest.raises(ValueError, match="retry_s"):
        ZenohSettings(mode=ZenohMode.CLIENT, connect=(net.endpoint,), retry_s=(2.0, 1.0))
    router_settings = ZenohSettings(mode=ZenohMode.ROUTER, listen=(net.endpoint,))
    router = net.open(router_settings, None)
    uav = net.connector(uav_sender(1), mode=ZenohMode.CLIENT)
    gcs = net.connector(GCS, mode=ZenohMode.CLIENT)
    latest: LatestValue[Received[TargetEstimate]] = LatestValue()
    uav.subscribe(KEYS.target, TargetEstimate, latest.put)
    pub = gcs.publisher(KEYS.target, TargetEstimate)

    def put() -> None:
        pub.put(TargetEstimate(position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0),
                               stamp=time.time()))

    wait_for(lambda: latest.version > 0, timeout=10.0, every=put)
    router.close()
    time.sleep(3.0)
    net.open(router_settings, None)
    restarted = time.monotonic()
    version = latest.version
    wait_for(lambda: latest.version > version, timeout=10.0, every=put)
    assert time.monotonic() - restarted < 2.5  # 1 s at most between attempts, plus load


def test_a_publisher_shared_by_threads_sends_its_sequence_in_order(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(6))
    queue: BoundedQueue[Received[UavState]] = BoundedQueue(10_000)
    sub = gcs.subscribe(KEYS.state(6), UavState, queue.put)
    pub = uav.publisher(KEYS.state(6), UavState, Qos.CONTROL)
    wait_for(lambda: len(queue), every=lambda: pub.put(state(6)))

    def burst() -> None:
        for _ in range(200):
            pub.put(state(6, x=7.0))

    threads = [threading.Thread(target=burst) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    got: list[Received[UavState]] = []  # burst messages are told apart by x = 7

    def final_arrived() -> bool:
        got.extend(queue.drain())
        return any(r.body.position[0] == 8.0 for r in got)

    # a final message, put until it arrives, marks the end (Zenoh may drop under congestion)
    wait_for(final_arrived, timeout=10.0, every=lambda: pub.put(state(6, x=8.0)))
    assert sub.rules.dropped[DropCause.REPLAYED] == 0  # no seq ever overtook an earlier one
    seqs = [r.header.seq for r in got]
    assert seqs == sorted(set(seqs))
    assert sum(r.body.position[0] == 7.0 for r in got) > 400  # most of the burst arrived


def test_two_publishers_on_one_key_share_its_sequence(net: Net) -> None:
    gcs = net.listener(GCS)
    uav = net.connector(uav_sender(8))
    queue: BoundedQueue[Received[UavState]] = BoundedQueue(1000)
    sub = gcs.subscribe(KEYS.state(8), UavState, queue.put)
    first = uav.publisher(KEYS.state(8), UavState)
    second = uav.publisher(KEYS.state(8), UavState)
    wait_for(lambda: len(queue), every=lambda: first.put(state(8)))
    for i in range(10):
        (first if i % 2 else second).put(state(8, x=100.0 + i))
    got: list[Received[UavState]] = []
    wait_for(lambda: got.extend(queue.drain()) or (got and got[-1].body.position[0] == 109.0))
    assert [r.body.position[0] for r in got if r.body.position[0] >= 100.0] == [
        100.0 + i for i in range(10)]
    assert sub.rules.dropped_total == 0


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (["mode=client"], "a client needs at least one router endpoint in 'connect'"),
        (["listen=['127.0.0.1:7447']"], "must look like 'tcp/<host>:<port>'"),
        (["listen=['tcp/127.0.0.1:1']", "lease_ms=10"], "lease_ms = 10: must be >= 500"),
        (["listen=['tcp/127.0.0.1:1']", "mode=bridge"], "mode = 'bridge'"),
        (["listen=['tcp/127.0.0.1:1']", "scouting=true"], "unknown setting"),
    ],
)
def test_zenoh_settings_errors_name_the_field(overrides: list[str], words: str) -> None:
    from infoswarm.config import load_settings
    from infoswarm.errors import SettingsError

    with pytest.raises(SettingsError, match=words):
        load_settings(ZenohSettings, None, overrides)


def test_a_one_shot_sender_waits_until_its_key_is_matched(net: Net) -> None:
    uav = net.listener(uav_sender(4))
    operator = net.connector(OPERATOR)
    pub = operator.publisher(KEYS.command(4), Command)
    assert not pub.wait_matched(0.2)  # nobody listens to cmd/4 yet
    commands: BoundedQueue[Received[Command]] = BoundedQueue()
    uav.subscribe(KEYS.command(4), Command, commands.put)
    assert pub.wait_matched(5.0)
    pub.put(Command(command_id=new_command_id(), kind=CommandKind.LAND, uav_id=4))
    got = commands.get(timeout=5.0)  # one put, no retries: it was matched
    assert got is not None and got.body.kind is CommandKind.LAND
    assert got.header.sender == OPERATOR
    pub.close()
    assert not pub.matched
