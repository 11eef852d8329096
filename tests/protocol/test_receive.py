"""The receive rules, pure and on an injected clock: each cause, and hypothesis on bytes."""

from __future__ import annotations

import itertools
import logging
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.clocks import MissionClock
from protocol.encoding import encode
from protocol.keys import MissionKeys
from protocol.messages import Envelope, Header, UavState
from protocol.receive import DropCause, ReceiveRules, ReceiveSettings, SharedDecodes

KEYS = MissionKeys("test")
NOW = 1_765_000_000.0
KEY = KEYS.state(2)
BOOT = "0123456789abcdef"


class Clock:
    def __init__(self, now: float = NOW) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def message(seq: int = 0, stamp: float = NOW, boot: str = BOOT, sender: str = "uav/2",
            uav_id: int = 2, x: float = 1.0) -> bytes:
    return encode(Envelope[UavState](
        header=Header(schema_version=1, sender=sender, boot=boot, seq=seq, stamp=stamp),
        body=UavState(uav_id=uav_id, position=(x, 2.0, 3.0), velocity=(0.0, 0.5, 0.0),
                      yaw=-1.0, stamp=stamp),
    ))


def rules(clock: Clock | None = None, **limits: Any) -> ReceiveRules[UavState]:
    return ReceiveRules(KEYS, UavState, ReceiveSettings(**limits), clock=clock or Clock())


def only_drop(r: ReceiveRules[UavState]) -> DropCause:
    causes = [c for c, n in r.dropped.items() if n]
    assert len(causes) == 1 and r.dropped[causes[0]] == 1, r.dropped
    return causes[0]


def test_a_valid_message_is_accepted_with_its_arrival_time() -> None:
    clock = Clock(NOW + 0.25)
    r = rules(clock)
    got = r.accept(KEY, message(seq=3))
    assert got is not None
    assert got.key == KEY and got.header.seq == 3 and got.body.uav_id == 2
    assert got.received_at == NOW + 0.25 and got.age == pytest.approx(0.25)
    assert r.accepted == 1 and r.dropped_total == 0


@pytest.mark.parametrize(
    ("key", "payload", "cause"),
    [
        (KEY, b"x" * 2000, DropCause.TOO_LARGE),
        (KEY, b"", DropCause.INVALID),
        (KEY, b"\x93\x01\x02", DropCause.INVALID),
        (KEY, message()[:-1], DropCause.INVALID),
        (KEY, message().replace(b"1.0,2.0", b"NaN,2.0"), DropCause.INVALID),
        (KEY, message().replace(b"1.0,2.0", b"1e400,2.0"), DropCause.INVALID),  # inf
        (KEY, message().replace(b'"yaw":-1.0', b'"yaw":-4.0'), DropCause.INVALID),
        (KEY, message().replace(b'"yaw"', b'"colour":1,"yaw"'), DropCause.INVALID),
        ("swarm/other/uav/2/state", message(), DropCause.INVALID),
        (KEYS.prefix + "/uav/02/state", message(), DropCause.INVALID),
        (KEY, message().replace(b'"schema_version":1', b'"schema_version":2'),
         DropCause.WRONG_VERSION),
        (KEY, message().replace(b'"schema_version":1,', b""), DropCause.INVALID),
        (KEY, message(sender="uav/3"), DropCause.WRONG_SENDER),
        (KEY, message(sender="gcs"), DropCause.WRONG_SENDER),
        (KEY, message(uav_id=3), DropCause.WRONG_SENDER),
        (KEY, message(stamp=NOW + 0.6), DropCause.FUTURE),
        (KEY, message(stamp=NOW - 1.1), DropCause.STALE),
    ],
)
def test_each_cause_is_dropped_and_counted(key: str, payload: bytes, cause: DropCause) -> None:
    r = rules(max_payload_bytes=1024)
    assert r.accept(key, payload) is None
    assert only_drop(r) is cause
    assert r.accepted == 0


def test_limits_are_inclusive_at_the_boundary() -> None:
    r = rules(max_age_s=1.0, max_future_s=0.5)
    assert r.accept(KEY, message(seq=0, stamp=NOW - 1.0)) is not None
    assert r.accept(KEY, message(seq=1, stamp=NOW + 0.5)) is not None


def test_replays_and_reorderings_are_refused_per_stream() -> None:
    r = rules()
    assert r.accept(KEY, message(seq=5)) is not None
    assert r.accept(KEY, message(seq=5)) is None  # a copy
    assert r.accept(KEY, message(seq=4)) is None  # an older one, late
    assert r.dropped[DropCause.REPLAYED] == 2
    assert r.accept(KEY, message(seq=9)) is not None  # gaps are fine
    # the same seq on another key of the same sender is another stream
    status_rules = ReceiveRules(KEYS, UavState, clock=Clock())
    assert status_rules.accept(KEYS.state(2), message(seq=9)) is not None


def test_the_messages_a_stream_skipped_are_counted_as_missed() -> None:
    """A gap in a stream's sequence numbers is what was sent and not taken in: lost on the
    way, or refused here; neither a copy, a late one nor a restarted sender is a gap."""
    r = rules()
    for seq in (3, 4, 7, 7, 5, 8):  # 5 and 6 missed; the copy of 7 and the late 5 refused
        r.accept(KEY, message(seq=seq))
    assert r.missed == 2 and r.dropped[DropCause.REPLAYED] == 2
    assert r.accept(KEY, message(seq=9, stamp=NOW - 5.0)) is None  # stale: refused ...
    assert r.accept(KEY, message(seq=10)) is not None
    assert r.missed == 3  # ... so missed by the stream as well
    assert r.accept(KEY, message(seq=0, boot="fedcba9876543210")) is not None
    assert r.accept(KEY, message(seq=12)) is not None  # the first boot's stream goes on
    assert r.missed == 4
    assert r.accept(KEYS.state(3), message(seq=50, sender="uav/3", uav_id=3)) is not None
    assert r.missed == 4  # a stream's first message is no gap


def test_a_restarted_sender_is_accepted_at_once() -> None:
    r = rules()
    assert r.accept(KEY, message(seq=1000)) is not None
    restarted = "fedcba9876543210"
    assert r.accept(KEY, message(seq=0, boot=restarted)) is not None
    assert r.accept(KEY, message(seq=1, boot=restarted)) is not None
    assert r.accept(KEY, message(seq=1000)) is None  # the old boot's copy is still refused


def test_a_forgotten_stream_can_only_be_replayed_stale() -> None:
    clock = Clock()
    r = rules(clock, max_age_s=1.0, max_future_s=0.5, max_streams=4)
    old = message(seq=7, stamp=NOW + 0.5)  # as far in the future as allowed
    assert r.accept(KEY, old) is not None
    clock.now = NOW + 1.5 + 1e-3  # just past max_age + max_future since it was heard
    assert r.accept(KEY, message(seq=0, boot="1111111111111111", stamp=clock.now)) is not None
    assert len(r._streams) == 1  # the first stream is forgotten ...
    assert r.accept(KEY, old) is None
    assert r.dropped[DropCause.STALE] == 1  # ... and its replay is stale anyway


def test_streams_are_bounded() -> None:
    r = rules(max_streams=8)
    for i in range(100):
        assert r.accept(KEY, message(boot=f"{i:016x}")) is not None
    assert len(r._streams) == 8


def test_each_cause_is_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    r = rules()
    with caplog.at_level(logging.WARNING, logger="protocol.receive"):
        for _ in range(5):
            r.accept(KEY, b"garbage")
            r.accept(KEY, message(stamp=NOW - 60.0))
    assert r.dropped[DropCause.INVALID] == 5 and r.dropped[DropCause.STALE] == 5
    lines = [rec.getMessage() for rec in caplog.records]
    assert len(lines) == 2
    assert "invalid" in lines[0] and KEY in lines[0]
    assert "stale" in lines[1] and "60.000 s old" in lines[1]


# ---- hypothesis -------------------------------------------------------------------------


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=400))
def test_random_bytes_are_never_accepted(payload: bytes) -> None:
    r = rules()
    assert r.accept(KEY, payload) is None
    assert r.dropped_total == 1


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), min_size=1, max_size=6))
def test_mutated_messages_are_dropped_or_still_valid(edits: list[tuple[int, int]]) -> None:
    data = bytearray(message(seq=1))
    for pos, byte in edits:
        data[pos % len(data)] = byte
    r = rules()
    got = r.accept(KEY, bytes(data))
    assert r.accepted + r.dropped_total == 1
    if got is not None:  # the mutation left a valid message: it obeys every rule
        assert got.header.sender == "uav/2" and got.body.uav_id == 2
        assert abs(got.header.stamp - NOW) <= 1.0
        assert UavState.model_validate(got.body.model_dump()) == got.body


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["a" * 16, "b" * 16, "c" * 16]),
                          st.integers(0, 20)), max_size=60))
def test_accepted_sequences_increase_per_boot(deliveries: list[tuple[str, int]]) -> None:
    r = rules()
    last: dict[str, int] = {}
    for boot, seq in deliveries:
        expected = seq > last.get(boot, -1)
        got = r.accept(KEY, message(seq=seq, boot=boot))
        assert (got is not None) == expected
        if expected:
            last[boot] = seq
    assert r.dropped[DropCause.REPLAYED] == r.dropped_total


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-5.0, 5.0), st.floats(0.05, 3.0), st.floats(0.0, 2.0))
def test_time_rules_match_their_definition(offset: float, max_age: float,
                                           max_future: float) -> None:
    r = rules(max_age_s=max_age, max_future_s=max_future)
    stamp = NOW + offset
    got = r.accept(KEY, message(stamp=stamp))
    if stamp - NOW > max_future:
        assert got is None and only_drop(r) is DropCause.FUTURE
    elif NOW - stamp > max_age:
        assert got is None and only_drop(r) is DropCause.STALE
    else:
        assert got is not None


def test_senders_are_judged_per_key_and_sender_however_often_each_comes() -> None:
    # the rules decide once per (key, sender) whether that sender may publish on that key
    r = rules()
    others = KEYS.state(3)
    verdicts = []
    for seq in range(6):
        verdicts.append(r.accept(KEY, message(seq=seq)) is not None)  # uav/2 on its own key
        verdicts.append(r.accept(KEY, message(seq=seq, sender="uav/3")) is not None)
        verdicts.append(r.accept(others, message(seq=seq, sender="uav/2")) is not None)
    assert verdicts == [True, False, False] * 6
    assert r.accepted == 6 and r.dropped[DropCause.WRONG_SENDER] == 12


def _delivery(boot: str, seq: int, kind: str) -> tuple[str, bytes]:
    if kind == "garbage":
        return KEY, b'{"header":' + bytes([48 + seq % 10])
    if kind == "stale":
        return KEY, message(seq=seq, boot=boot, stamp=NOW - 5.0)
    if kind == "intruder":
        return KEY, message(seq=seq, boot=boot, sender="uav/3")
    if kind == "elsewhere":  # another UAV's key, by its own UAV
        return KEYS.state(4), message(seq=seq, boot=boot, sender="uav/4", uav_id=4)
    return KEY, message(seq=seq, boot=boot)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["a" * 16, "b" * 16]), st.integers(0, 12),
                          st.sampled_from(["ok", "ok", "ok", "stale", "garbage", "intruder",
                                           "elsewhere"])), max_size=40),
       st.lists(st.integers(0, 40), max_size=8))
def test_a_batch_is_judged_as_its_messages_one_by_one(
        deliveries: list[tuple[str, int, str]], cuts: list[int]) -> None:
    one, many = rules(), rules()
    arrived = [_delivery(*d) for d in deliveries]
    singly = [r for key, payload in arrived if (r := one.accept(key, payload)) is not None]
    bounds = sorted({0, len(arrived), *(c for c in cuts if c <= len(arrived))})
    batched = []
    for a, b in itertools.pairwise(bounds):
        batched += many.accept_many([(key, payload, None) for key, payload in arrived[a:b]])
    assert [(r.key, r.header.boot, r.header.seq) for r in batched] == [
        (r.key, r.header.boot, r.header.seq) for r in singly]
    assert many.dropped == one.dropped and many.accepted == one.accepted


def test_a_batch_feeds_the_mission_clock_what_its_samples_would_one_by_one() -> None:
    local = Clock(NOW)
    each, batch = MissionClock(local), MissionClock(local)
    r = ReceiveRules(KEYS, UavState, clock=batch, mission_clock=batch)
    for k, router_delays in enumerate(([0.004, 0.001, 0.007], [0.003], [0.009, 0.002])):
        local.now = NOW + k
        stamps = [local.now - 0.25 - d for d in router_delays]  # the router 0.25 s behind
        for s in stamps:
            each.observe(s)
        r.accept_many([(KEY, message(seq=10 * k + i, stamp=s - 0.01), s)
                       for i, s in enumerate(stamps)])
        assert batch.offset_s == each.offset_s == pytest.approx(0.251)
    assert r.accepted == 6


def shared_rules(decodes: SharedDecodes, clock: Clock | None = None) -> ReceiveRules[UavState]:
    return ReceiveRules(KEYS, UavState, clock=clock or Clock(), decodes=decodes)


def test_receivers_sharing_decodes_parse_a_message_once_and_judge_it_each() -> None:
    decodes = SharedDecodes()
    a, b = shared_rules(decodes), shared_rules(decodes)
    first = message(seq=1)
    got_a, got_b = a.accept(KEY, first), b.accept(KEY, bytes(first))  # equal, not the same
    assert got_a is not None and got_b is not None
    assert got_b.body is got_a.body and got_b.header is got_a.header
    assert (decodes.misses, decodes.hits) == (1, 1)
    # every rule but the parse is still each receiver's own: a replay to one, not the other
    assert a.accept(KEY, first) is None and a.dropped[DropCause.REPLAYED] == 1
    c = shared_rules(decodes, Clock(NOW + 5.0))  # and the clock: stale to a later receiver
    assert c.accept(KEY, first) is None and c.dropped[DropCause.STALE] == 1
    assert decodes.hits == 3
    # a sender that may not say it on this key is refused however it was decoded
    assert b.accept(KEYS.state(4), first) is None and b.dropped[DropCause.WRONG_SENDER] == 1


def test_a_refused_payload_is_not_kept_and_each_receiver_counts_it() -> None:
    decodes = SharedDecodes()
    a, b = shared_rules(decodes), shared_rules(decodes)
    garbage = message(seq=1).replace(b'"seq":1', b'"seq":-1')
    assert a.accept(KEY, garbage) is None and b.accept(KEY, garbage) is None
    assert only_drop(a) is only_drop(b) is DropCause.INVALID
    assert (decodes.hits, decodes.misses) == (0, 0)


def test_shared_decodes_are_bounded() -> None:
    decodes = SharedDecodes(capacity=4)
    r = shared_rules(decodes)
    for seq in range(10):
        assert r.accept(KEY, message(seq=seq)) is not None
        assert len(decodes._kept) <= 4
    assert decodes.misses == 10 and decodes.hits == 0
    with pytest.raises(ValueError, match="at least 1"):
        SharedDecodes(capacity=0)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["a" * 16, "b" * 16]), st.integers(0, 12),
                          st.sampled_from(["ok", "ok", "ok", "stale", "garbage", "intruder",
                                           "elsewhere"])), max_size=40),
       st.integers(1, 8))
def test_receivers_sharing_decodes_judge_as_receivers_alone(
        deliveries: list[tuple[str, int, str]], capacity: int) -> None:
    """Three receivers take in the same stream, in turn: with decodes shared (of any
    capacity) each accepts and drops exactly what it would alone."""
    arrived = [_delivery(*d) for d in deliveries]
    decodes = SharedDecodes(capacity)
    alone, shared = [rules() for _ in range(3)], [shared_rules(decodes) for _ in range(3)]
    for key, payload in arrived:
        for r0, r1 in zip(alone, shared, strict=True):
            g0, g1 = r0.accept(key, payload), r1.accept(key, payload)
            assert (g0 is None) == (g1 is None)
            if g0 is not None and g1 is not None:
                assert (g1.header, g1.body) == (g0.header, g0.body)
    for r0, r1 in zip(alone, shared, strict=True):
        assert r1.dropped == r0.dropped and r1.accepted == r0.accepted


def test_of_a_backlog_only_each_keys_newest_is_judged_and_the_rest_is_not_missed() -> None:
    """A consumer that fell behind takes in its backlog at the cost of one message a key:
    the older ones are superseded, never decoded (the body check sees only the newest), and
    not counted as missed; a gap past them still is."""
    checked: list[tuple[int, float]] = []

    def check(body: UavState, header: Header, now: float) -> None:
        checked.append((body.uav_id, body.position[0]))

    r = ReceiveRules(KEYS, UavState, clock=Clock(), check=check)
    other = KEYS.state(3)
    backlog = [a for s in range(20) for a in (  # the two keys' messages interleaved
        (KEY, message(seq=s, x=float(s)), None),
        (other, message(seq=100 + s, sender="uav/3", uav_id=3, x=100.0 + s), None))]
    got = r.accept_newest(backlog)
    assert sorted((m.key, m.header.seq) for m in got) == [(KEY, 19), (other, 119)]
    assert sorted(checked) == [(2, 19.0), (3, 119.0)]
    assert r.superseded == 38 and r.missed == 0 and r.accepted == 2 and r.dropped_total == 0
    got = r.accept_newest([(KEY, message(seq=s), None) for s in (20, 21, 25)])
    assert [m.header.seq for m in got] == [25]  # 20 and 21 superseded, 22-24 lost
    assert r.superseded == 40 and r.missed == 3


def test_a_refused_newest_gives_way_to_the_one_before_it() -> None:
    r = rules()
    intruder = (KEY, message(seq=9, sender="uav/3"), None)
    arrived = [(KEY, message(seq=s), None) for s in range(5)]
    got = r.accept_newest([*arrived, (KEY, b'{"header":', None), intruder])
    assert [m.header.seq for m in got] == [4]  # the garbage and the intruder judged, refused
    assert r.dropped[DropCause.INVALID] == 1 and r.dropped[DropCause.WRONG_SENDER] == 1
    assert r.superseded == 4 and r.missed == 0


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.lists(st.tuples(st.sampled_from(["a" * 16, "b" * 16]), st.integers(0, 12),
                                   st.sampled_from(["ok", "ok", "ok", "stale", "garbage",
                                                    "intruder", "elsewhere"])),
                         max_size=12), max_size=5))
def test_newest_of_each_key_matches_judging_each_key_back_from_its_newest(
        batches: list[list[tuple[str, int, str]]]) -> None:
    """``accept_newest`` against its definition, one message at a time with ``accept``: of
    each key's arrivals, from the newest back, the first that the rules accept; everything
    before that one superseded, everything judged counted as ``accept`` counts it."""
    ref, newest = rules(), rules()
    judged = total = 0
    for batch in batches:
        arrived = [(*_delivery(*d), None) for d in batch]
        expected = []
        for key in dict.fromkeys(a[0] for a in arrived):
            for _, payload, _ in reversed([a for a in arrived if a[0] == key]):
                judged += 1
                if (m := ref.accept(key, payload)) is not None:
                    expected.append(m)
                    break
        total += len(arrived)
        got = newest.accept_newest(arrived)
        assert [(m.key, m.header.boot, m.header.seq) for m in got] == [
            (m.key, m.header.boot, m.header.seq) for m in expected]
    assert newest.dropped == ref.dropped and newest.accepted == ref.accepted
    assert newest.superseded == total - judged
    assert newest.missed <= ref.missed  # the superseded are not missed
