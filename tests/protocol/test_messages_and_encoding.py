"""The message schemas (what they refuse) and the encoding (round trips, by hypothesis)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from infoswarm.domain.plan import Plan
from protocol.encoding import decode, encode, peek_schema_version
from protocol.errors import DecodeError
from protocol.messages import (
    Ack,
    AckResult,
    Command,
    CommandKind,
    Envelope,
    Failsafe,
    GeodeticOrigin,
    Header,
    Lifecycle,
    PlanMessage,
    TargetEstimate,
    UavState,
    UavStatus,
)

NOW = 1_765_000_000.0


def finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec(lo: float, hi: float) -> st.SearchStrategy[tuple[float, float, float]]:
    return st.tuples(finite(lo, hi), finite(lo, hi), finite(lo, hi))


uav_ids = st.integers(0, 255)
stamps = finite(0.0, 1e11)
ids = st.text("abcdef0123456789-_.:", min_size=1, max_size=64)

headers = st.builds(
    Header, schema_version=st.just(1),
    sender=st.one_of(st.sampled_from(["gcs", "operator"]), uav_ids.map(lambda i: f"uav/{i}")),
    boot=st.text("0123456789abcdef", min_size=16, max_size=16),
    seq=st.integers(0, 2**63 - 1), stamp=stamps,
)
states = st.builds(UavState, uav_id=uav_ids, position=vec(-1e5, 1e5),
                   velocity=vec(-100, 100), yaw=finite(-math.pi, math.pi), stamp=stamps)
targets = st.builds(TargetEstimate, position=vec(-1e5, 1e5), velocity=vec(-100, 100),
                    position_sigma=vec(0, 1e4), velocity_sigma=vec(0, 100), stamp=stamps)
statuses = st.builds(
    UavStatus, uav_id=uav_ids, lifecycle=st.sampled_from(Lifecycle),
    mode=st.text(max_size=32), armed=st.booleans(),
    link_age_s=st.none() | finite(0, 1e6), failsafe=st.sampled_from(Failsafe),
    plan_id=st.none() | st.text(max_size=64),
    counters=st.dictionaries(st.text("abc_.09", min_size=1, max_size=48),
                             st.integers(0, 2**63 - 1), max_size=8),
)
commands = st.sampled_from(CommandKind).flatmap(
    lambda kind: st.builds(
        Command, command_id=ids, kind=st.just(kind), uav_id=st.none() | uav_ids,
        altitude_m=finite(0.1, 500.0) if kind is CommandKind.TAKEOFF else st.none(),
        plan_id=(st.none() | ids) if kind is CommandKind.START_FORMATION else st.none(),
    )
)
acks = st.builds(Ack, command_id=ids, uav_id=uav_ids, result=st.sampled_from(AckResult),
                 reason=st.text(min_size=1, max_size=200))


@st.composite
def plans(draw: st.DrawFn) -> PlanMessage:
    m = draw(st.integers(1, 12))
    offsets = draw(st.lists(vec(-200, 200), min_size=m, max_size=m))
    plan = Plan.model_validate({
        "plan_id": draw(ids), "created_unix": draw(stamps), "variant": "refined",
        "ground": draw(st.booleans()), "target": draw(vec(-1e3, 1e3)),
        "slots": [{"index": i, "sensor": draw(st.sampled_from(["camera", "lidar"])),
                   "offset": o, "uav_id": i} for i, o in enumerate(offsets)],
        "edges": [(i, i + 1) for i in range(m - 1)], "leader": draw(st.integers(0, m - 1)),
        "figures": {"logdet_f": draw(finite(-50, 50)), "objective_j": draw(finite(-50, 50)),
                    "gamma": draw(finite(0, 1)), "sinr_mean_db": draw(finite(-20, 60)),
                    "sinr_min_db": draw(finite(-20, 60)), "sinr_floor_met": draw(st.booleans())},
    })
    origin = draw(st.none() | st.builds(GeodeticOrigin, lat_deg=finite(-90, 90),
                                        lon_deg=finite(-180, 180), alt_m=finite(-500, 9000)))
    return PlanMessage(plan=plan, origin=origin)


bodies = st.one_of(states, targets, statuses, commands, acks, plans())


@settings(max_examples=400, deadline=None, derandomize=True)
@given(headers, bodies)
def test_every_envelope_survives_the_round_trip_exactly(header: Header, body: BaseModel) -> None:
    model = Envelope[type(body)]  # type: ignore[misc]
    message = model(header=header, body=body)
    data = encode(message)
    assert isinstance(data, bytes)
    again = decode(model, data)
    assert again == message
    assert encode(again) == data  # the encoding is canonical for a given message
    assert peek_schema_version(data) == 1


def test_decode_names_the_first_problem() -> None:
    with pytest.raises(DecodeError, match=r"not a UavState: position.*finite"):
        decode(UavState, b'{"uav_id":1,"position":[NaN,0,0],"velocity":[0,0,0],'
                         b'"yaw":0,"stamp":1}')
    with pytest.raises(DecodeError, match="Invalid JSON"):
        decode(UavState, b"\x00")


def state_dict(**changes: Any) -> dict[str, Any]:
    data: dict[str, Any] = {"uav_id": 1, "position": (1.0, 2.0, 3.0),
                            "velocity": (0.0, 0.0, 0.0), "yaw": 0.0, "stamp": NOW}
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"position": (math.nan, 0.0, 0.0)}, "finite"),
        ({"velocity": (0.0, math.inf, 0.0)}, "finite"),
        ({"velocity": (0.0, 101.0, 0.0)}, "less than or equal to 100"),
        ({"position": (0.0, 0.0, -2e5)}, "greater than or equal to -100000"),
        ({"yaw": 3.2}, "less than or equal to 3.14159"),
        ({"uav_id": 256}, "less than or equal to 255"),
        ({"uav_id": True}, "valid integer"),
        ({"stamp": -1.0}, "greater than or equal to 0"),
        ({"colour": "red"}, "Extra inputs"),
    ],
)
def test_uav_state_refuses_what_no_aircraft_should_get(changes: dict[str, Any],
                                                       words: str) -> None:
    with pytest.raises(ValidationError, match=words):
        UavState.model_validate(state_dict(**changes))


def test_commands_carry_exactly_their_arguments() -> None:
    Command(command_id="c1", kind=CommandKind.TAKEOFF, altitude_m=10.0)
    Command(command_id="c2", kind=CommandKind.START_FORMATION, plan_id="p1", uav_id=3)
    with pytest.raises(ValidationError, match="altitude_m is required for takeoff"):
        Command(command_id="c3", kind=CommandKind.TAKEOFF)
    with pytest.raises(ValidationError, match="only for takeoff"):
        Command(command_id="c4", kind=CommandKind.LAND, altitude_m=10.0)
    with pytest.raises(ValidationError, match="only for start_formation"):
        Command(command_id="c5", kind=CommandKind.HOLD, plan_id="p1")
    with pytest.raises(ValidationError, match="pattern"):
        Command(command_id="no spaces", kind=CommandKind.HOLD)


def test_an_ack_that_is_not_accepted_says_why() -> None:
    Ack(command_id="c1", uav_id=2, result=AckResult.ACCEPTED)
    with pytest.raises(ValidationError, match="refused ack must give its reason"):
        Ack(command_id="c1", uav_id=2, result=AckResult.REFUSED)


@pytest.mark.parametrize("sender", ["", "GCS", "uav", "uav/", "uav/01", "uav/256", "uav/-1",
                                    "uav/1/2", "pilot"])
def test_header_refuses_unknown_senders(sender: str) -> None:
    with pytest.raises(ValidationError, match="sender"):
        Header(schema_version=1, sender=sender, boot="0" * 16, seq=0, stamp=NOW)


def test_messages_are_immutable() -> None:
    s = UavState.model_validate(state_dict())
    with pytest.raises(ValidationError, match="frozen"):
        s.yaw = 1.0  # type: ignore[misc]


def _key_and_sender(body: BaseModel) -> tuple[str, str]:
    from protocol.keys import MissionKeys

    keys = MissionKeys("test")
    uav = getattr(body, "uav_id", None)
    match body:
        case PlanMessage():
            return keys.plan, "gcs"
        case TargetEstimate():
            return keys.target, "gcs"
        case Command():
            return (keys.command_all if uav is None else keys.command(uav)), "operator"
        case Ack():
            return keys.ack(uav), f"uav/{uav}"
        case UavState():
            return keys.state(uav), f"uav/{uav}"
        case _:
            return keys.status(uav), f"uav/{uav}"


@settings(max_examples=300, deadline=None, derandomize=True)
@given(bodies, st.integers(0, 2**40), st.lists(st.tuples(st.integers(0, 10**6),
                                                         st.integers(0, 255)), max_size=4))
def test_every_body_on_its_key_passes_the_rules_and_mutants_never_break_them(
    body: BaseModel, seq: int, edits: list[tuple[int, int]]
) -> None:
    from protocol.keys import MissionKeys
    from protocol.messages import BODY_OF_KIND
    from protocol.receive import ReceiveRules

    keys = MissionKeys("test")
    key, sender = _key_and_sender(body)
    body_type = BODY_OF_KIND[keys.parse(key).kind]
    assert type(body) is body_type
    envelope = Envelope[body_type](  # type: ignore[valid-type]
        header=Header(schema_version=1, sender=sender, boot="0" * 16, seq=seq, stamp=NOW),
        body=body)
    rules = ReceiveRules(keys, body_type, clock=lambda: NOW)
    got = rules.accept(key, encode(envelope))
    assert got is not None and got.body == body and got.header == envelope.header
    data = bytearray(encode(envelope.model_copy(
        update={"header": envelope.header.model_copy(update={"seq": seq + 1})})))
    for pos, byte in edits:
        data[pos % len(data)] = byte
    mutant = rules.accept(key, bytes(data))
    assert rules.accepted + rules.dropped_total == 2
    if mutant is not None:  # still a valid message from the key's sender, never a replay
        assert mutant.header.seq > seq
        assert mutant.header.sender == sender or (key.split("/")[2] == "cmd"
                                                  and mutant.header.sender == "gcs")
        assert body_type.model_validate(mutant.body.model_dump()) == mutant.body
