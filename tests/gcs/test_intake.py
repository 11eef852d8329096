"""The ground's intakes (gcs.intake): every UAV's states drained by one thread at its rate,
and bursts taken on one wake-up each, over real Zenoh sessions on loopback."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import pytest

from gcs.intake import BurstIntake, Intake
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import UavState
from protocol.receive import Received
from protocol.testing import LoopbackNet, wait_for
from protocol.transport import DrainedSubscription, Publisher, Qos

KEYS = MissionKeys("intake")


def state(uav_id: int, x: float) -> UavState:
    return UavState(uav_id=uav_id, position=(x, 2.0, 10.0), velocity=(0.0, 0.0, 0.0),
                    yaw=0.0, stamp=time.time())


@dataclass
class Six:
    """Six UAVs' publishers of their states, the ground's drained subscription to them, and
    a sink that keeps what it is given: the messages, the calls' sizes, the threads."""

    sub: DrainedSubscription[UavState]
    pubs: list[Publisher[UavState]]
    got: list[Received[UavState]] = field(default_factory=list)
    calls: list[int] = field(default_factory=list)
    threads: set[str] = field(default_factory=set)

    def sink(self, msgs: list[Received[UavState]]) -> None:
        self.got.extend(msgs)
        self.calls.append(len(msgs))
        self.threads.add(threading.current_thread().name)


def six_uavs(net: LoopbackNet, capacity: int) -> Six:
    ground = net.listener(GCS)
    fleet = [net.connector(uav_sender(u)) for u in range(1, 7)]
    sub = ground.subscribe_drained(KEYS.all_states, UavState, capacity=capacity)
    pubs = [t.publisher(KEYS.state(u), UavState, Qos.STREAM)
            for u, t in enumerate(fleet, start=1)]
    for p in pubs:
        p.wait_matched(10.0)
    return Six(sub, pubs)


def test_the_intake_takes_every_state_in_rounds_at_its_rate(net: LoopbackNet) -> None:
    six = six_uavs(net, capacity=4096)
    sub, pubs, sink = six.sub, six.pubs, six.sink
    got, calls, threads = six.got, six.calls, six.threads
    intake = Intake(sub, sink, period_s=0.05, name="test intake")
    intake.start()
    t0 = time.monotonic()
    wait_for(lambda: got, every=lambda: pubs[0].put(state(1, -1.0)))
    before = len(got)
    per_uav = 100
    for i in range(per_uav):  # 600 states in about 0.5 s, 1200 a second
        for u, p in enumerate(pubs, start=1):
            p.put(state(u, float(i)))
        time.sleep(0.005)
    wait_for(lambda: sum(1 for r in got[before:] if r.body.position[0] >= 0.0) == 6 * per_uav)
    elapsed = time.monotonic() - t0
    intake.close()
    assert intake.errors == 0
    assert threads == {"test intake"}  # never on Zenoh's thread
    for u in range(1, 7):  # each UAV's states complete and in order
        xs = [r.body.position[0] for r in got if r.header.sender == uav_sender(u)
              and r.body.position[0] >= 0.0]
        assert xs == [float(i) for i in range(per_uav)]
    # a round a period, however many states came: far fewer calls than states
    assert intake.rounds <= elapsed / 0.05 + 3
    assert len(calls) <= intake.rounds  # one call a round at most
    assert len(calls) <= len(got) // 2  # not one a state


def test_a_failing_sink_is_counted_and_the_intake_goes_on(net: LoopbackNet) -> None:
    ground = net.listener(GCS)
    uav = net.connector(uav_sender(2))
    sub = ground.subscribe_drained(KEYS.all_states, UavState, capacity=256)
    pub = uav.publisher(KEYS.state(2), UavState, Qos.STREAM)
    got: list[float] = []

    def sink(msgs: list[Received[UavState]]) -> None:
        got.extend(r.body.position[0] for r in msgs)
        if any(r.body.position[0] < 0.0 for r in msgs):
            raise RuntimeError("a sink that fails on a negative x")

    intake = Intake(sub, sink, period_s=0.02)
    intake.start()
    try:
        wait_for(lambda: intake.errors >= 2, every=lambda: pub.put(state(2, -1.0)))
        wait_for(lambda: got and got[-1] == 5.0, every=lambda: pub.put(state(2, 5.0)))
    finally:
        intake.close()
    assert not intake.running  # closed: the thread has ended
    with pytest.raises(ValueError, match="period_s"):
        Intake(sub, sink, period_s=0.0)


def test_the_burst_intake_is_woken_once_a_burst_and_ends_when_closed(net: LoopbackNet) -> None:
    """Six UAVs put one message each at once, 40 times 40 ms apart: the burst intake hands
    them on in about one call a burst (a callback makes six), every one in order, on its own
    thread; closed while it waits, its thread ends at once."""
    six = six_uavs(net, capacity=1024)
    sub, pubs, sink = six.sub, six.pubs, six.sink
    got, calls, threads = six.got, six.calls, six.threads
    intake = BurstIntake(sub, sink, gather_s=0.005, name="test bursts")
    intake.start()
    wait_for(lambda: got, every=lambda: pubs[0].put(state(1, -1.0)))
    before, bursts = len(calls), 40
    for i in range(bursts):
        for u, p in enumerate(pubs, start=1):
            p.put(state(u, float(i)))
        time.sleep(0.04)
    wait_for(lambda: sum(1 for r in got if r.body.position[0] >= 0.0) == 6 * bursts)
    assert threads == {"test bursts"}
    for u in range(1, 7):
        xs = [r.body.position[0] for r in got if r.header.sender == uav_sender(u)
              and r.body.position[0] >= 0.0]
        assert xs == [float(i) for i in range(bursts)]
    assert len(calls) - before <= 2 * bursts  # about one a burst: not one a message (240)
    assert sum(calls[before:]) / (len(calls) - before) >= 3.0  # most of a burst together
    t0 = time.monotonic()
    intake.close()  # nothing is coming: it is waiting
    assert not intake.running and time.monotonic() - t0 < 1.0
    assert intake.errors == 0
    with pytest.raises(ValueError, match="gather_s"):
        BurstIntake(sub, sink, gather_s=-0.1)
