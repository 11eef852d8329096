"""Key expressions (every key parses back to what it is) and the hand-over channels."""

from __future__ import annotations

import threading

import pytest

from protocol.channels import BoundedQueue, LatestByKey, LatestValue
from protocol.errors import InvalidKeyError
from protocol.keys import (
    GCS,
    OPERATOR,
    KeyKind,
    MissionKeys,
    ParsedKey,
    check_sender,
    sender_allowed,
    uav_sender,
)

KEYS = MissionKeys("m-1")


def test_every_key_parses_back_to_its_kind_and_uav() -> None:
    for uav in range(256):  # every id: exhaustive beats sampled
        table = {
            KEYS.command(uav): ParsedKey(KeyKind.COMMAND, uav),
            KEYS.ack(uav): ParsedKey(KeyKind.ACK, uav),
            KEYS.state(uav): ParsedKey(KeyKind.STATE, uav),
            KEYS.status(uav): ParsedKey(KeyKind.STATUS, uav),
            KEYS.beacon(uav): ParsedKey(KeyKind.BEACON, uav),
            KEYS.alive_uav(uav): ParsedKey(KeyKind.ALIVE_UAV, uav),
            KEYS.plan: ParsedKey(KeyKind.PLAN),
            KEYS.target: ParsedKey(KeyKind.TARGET),
            KEYS.command_all: ParsedKey(KeyKind.COMMAND_ALL),
            KEYS.alive_gcs: ParsedKey(KeyKind.ALIVE_GCS),
        }
        for key, parsed in table.items():
            assert key.startswith("swarm/m-1/")
            assert KEYS.parse(key) == parsed


def test_the_key_table_is_as_documented() -> None:
    assert KEYS.state(3) == "swarm/m-1/uav/3/state"
    assert KEYS.command(0) == "swarm/m-1/cmd/0"
    assert KEYS.all_states == "swarm/m-1/uav/*/state"
    assert KEYS.beacon(7) == "swarm/m-1/uav/7/beacon"
    assert KEYS.all_beacons == "swarm/m-1/uav/*/beacon"
    assert MissionKeys("x", root="fleet").plan == "fleet/x/plan"


@pytest.mark.parametrize("name", ["", "A", "-a", "a/b", "a*", "a b", "é", "x" * 33, "$x"])
def test_mission_names_are_checked(name: str) -> None:
    with pytest.raises(InvalidKeyError, match="mission name"):
        MissionKeys(name)


@pytest.mark.parametrize("uav", [-1, 256, True, 1.0])
def test_uav_ids_are_checked(uav: object) -> None:
    with pytest.raises(InvalidKeyError, match="UAV id"):
        KEYS.state(uav)  # type: ignore[arg-type]


@pytest.mark.parametrize("key", [
    "swarm/m-2/plan", "swarm/m-1", "swarm/m-1/", "swarm/m-1/plan/x", "swarm/m-1/uav/3",
    "swarm/m-1/uav/03/state", "swarm/m-1/uav/256/state", "swarm/m-1/uav/x/state",
    "swarm/m-1/cmd/", "swarm/m-1/alive/uav", "swarm/m-1/uav/*/state",
])
def test_foreign_or_malformed_keys_are_refused(key: str) -> None:
    with pytest.raises(InvalidKeyError):
        KEYS.parse(key)


def test_who_may_publish_where() -> None:
    def allowed(key: str, sender: str) -> bool:
        return sender_allowed(KEYS.parse(key), sender)

    assert allowed(KEYS.state(3), "uav/3") and not allowed(KEYS.state(3), "uav/4")
    assert not allowed(KEYS.state(3), GCS)
    assert allowed(KEYS.beacon(3), "uav/3") and not allowed(KEYS.beacon(3), "uav/4")
    assert not allowed(KEYS.beacon(3), GCS)
    assert allowed(KEYS.ack(3), "uav/3") and not allowed(KEYS.ack(3), OPERATOR)
    assert allowed(KEYS.plan, GCS) and not allowed(KEYS.plan, OPERATOR)
    assert not allowed(KEYS.target, "uav/1")
    for key in (KEYS.command(2), KEYS.command_all):
        assert allowed(key, GCS) and allowed(key, OPERATOR) and not allowed(key, "uav/2")
    assert check_sender(uav_sender(255)) == "uav/255"


def test_latest_value_under_a_concurrent_writer() -> None:
    latest: LatestValue[int] = LatestValue()
    n = 20_000
    seen: list[int] = []

    def write() -> None:
        for i in range(n):
            latest.put(i)

    writer = threading.Thread(target=write)
    writer.start()
    while writer.is_alive():
        value = latest.get()
        if value is not None:
            seen.append(value)
    writer.join()
    assert seen == sorted(seen)  # never goes back in time
    assert latest.get() == n - 1 and latest.version == n
    assert latest.take() == n - 1 and latest.get() is None


def test_latest_value_wait_returns_on_a_put_or_the_deadline() -> None:
    latest: LatestValue[str] = LatestValue()
    assert latest.wait(0.01) is None
    timer = threading.Timer(0.02, latest.put, args=("x",))
    timer.start()
    try:
        assert latest.wait(5.0) == "x"
    finally:
        timer.cancel()
    assert latest.wait(0.01, newer_than=latest.version) is None


def test_latest_by_key_and_bounded_queue() -> None:
    by_key: LatestByKey[int] = LatestByKey()
    for i in range(10):
        by_key.put(f"k{i % 3}", i)
    assert by_key.snapshot() == {"k0": 9, "k1": 7, "k2": 8}
    by_key.discard("k0")
    assert by_key.get("k0") is None

    queue: BoundedQueue[int] = BoundedQueue(capacity=4)
    for i in range(10):
        queue.put(i)
    assert queue.overflowed == 6 and len(queue) == 4
    assert queue.get() == 6
    assert queue.drain() == [7, 8, 9]
    assert queue.get(timeout=0.01) is None
    with pytest.raises(ValueError, match="capacity"):
        BoundedQueue(0)


def test_the_sender_pattern_agrees_with_the_uav_id_rule() -> None:
    for n in range(-5, 2000):  # exhaustive over every width the pattern distinguishes
        sender = f"uav/{n}"
        if 0 <= n <= 255:
            assert check_sender(sender) == sender == uav_sender(n)
        else:
            with pytest.raises(InvalidKeyError):
                check_sender(sender)
        with pytest.raises(InvalidKeyError):
            check_sender(f"uav/0{n}" if n >= 0 else "uav/")
