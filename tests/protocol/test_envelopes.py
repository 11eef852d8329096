"""A publisher's envelopes (protocol.envelopes): the same bytes as the models would give."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from pydantic import BaseModel, ValidationError

from protocol.encoding import decode, encode
from protocol.envelopes import HeaderStream
from protocol.messages import Envelope, Header, TargetEstimate, UavState
from tests.protocol.test_messages_and_encoding import bodies, headers, stamps


@settings(max_examples=400, deadline=None, derandomize=True)
@given(headers, bodies, stamps)
def test_the_fast_envelope_is_the_models_envelope_byte_for_byte(
    header: Header, body: BaseModel, stamp: float
) -> None:
    stream = HeaderStream(header.sender, header.boot, lambda: stamp)
    stream._seq = header.seq
    model = Envelope[type(body)]  # type: ignore[misc]
    data = stream.encode(model, body, type(body))
    want = encode(model(header=header.model_copy(update={"stamp": stamp}), body=body))
    assert data == want
    assert decode(model, data).body == body


def test_seqs_count_up_across_both_paths_and_stamps_come_from_the_clock() -> None:
    ticks = itertools.count(1000)
    stream = HeaderStream("uav/3", "0123456789abcdef", lambda: float(next(ticks)))
    state = UavState(uav_id=3, position=(1.0, 2.0, 3.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                     stamp=5.0)
    model = Envelope[UavState]
    first = decode(model, stream.encode(model, state, UavState))
    header = stream.next()  # the model path (a query's answer) shares the sequence
    third = decode(model, stream.encode(model, state, UavState))
    assert [first.header.seq, header.seq, third.header.seq] == [0, 1, 2]
    assert [first.header.stamp, header.stamp, third.header.stamp] == [1000.0, 1001.0, 1002.0]


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -1.0, 2e11])
def test_a_clock_out_of_the_headers_range_is_refused_as_the_model_refuses_it(
    stamp: float,
) -> None:
    stream = HeaderStream("gcs", "0123456789abcdef", lambda: stamp)
    state = UavState(uav_id=1, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                     stamp=1.0)
    with pytest.raises(ValidationError):
        stream.encode(Envelope[UavState], state, UavState)


def test_a_body_of_another_type_takes_the_models_path_and_is_refused() -> None:
    stream = HeaderStream("gcs", "0123456789abcdef", lambda: 1.0)
    target = TargetEstimate(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), stamp=1.0)
    with pytest.raises(ValidationError):
        stream.encode(Envelope[UavState], target, UavState)  # type: ignore[arg-type]


@pytest.mark.parametrize(("sender", "boot"), [("uav/x", "0123456789abcdef"),
                                              ("gcs", "0123"), ('gcs"', "0123456789abcdef")])
def test_a_stream_refuses_a_sender_or_boot_the_header_refuses(sender: str, boot: str) -> None:
    with pytest.raises(ValidationError):
        HeaderStream(sender, boot, lambda: 1.0)
