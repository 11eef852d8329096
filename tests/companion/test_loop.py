"""companion.loop: when companions tick, several in one thread, over real MAVLink links."""

from __future__ import annotations

import socket
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from itertools import pairwise

import pytest
from pymavlink.dialects.v20 import common as mav  # an autopilot's MAVLink 2 frames

from companion.link.mavlink import MavlinkLink
from companion.loop import run_companions
from companion.settings import MavlinkSettings
from companion.testing import FleetFactory
from infoswarm.errors import LinkError
from protocol.testing import wait_for
from sim_bridge.mock import free_port_block

PERIOD = 0.02
EARLIEST = 0.25 * PERIOD  # the soonest a tick follows the last (the loop's rule)
LATEST = 1.5 * PERIOD  # a tick without a position


class Recorder:
    """A companion as the loop sees it, recording each tick and each report: when, and the
    newest position its link had then. After a stop it asks for five more ticks."""

    def __init__(self, link: MavlinkLink, period: float = PERIOD, cost_s: float = 0.0,
                 events: list[tuple[str, int]] | None = None, name: int = 0) -> None:
        self.link = link
        self.period = period
        self.cost_s = cost_s  # each tick takes this long
        self.events = events if events is not None else []  # ("tick" | "report", name)
        self.name = name
        self.ticks: list[tuple[float, float]] = []  # (monotonic, fix received_at or -1)
        self.reports: list[tuple[float, float]] = []  # the same, at each report
        self.ages: list[float] = []  # how old the newest fix was at each tick (its own stamp)
        self.heard: list[float] = []  # how long ago the autopilot was last heard, per tick
        self.stall_s = 0.0  # the next tick takes this long, once
        self.stop_asked_at: int | None = None
        self.closed = False

    def tick(self) -> None:
        fix = self.link.telemetry().fix
        now = time.monotonic()
        self.ticks.append((now, -1.0 if fix is None else fix.received_at))
        tel = self.link.telemetry()
        if fix is not None:
            self.ages.append(now - fix.taken_at)
        if tel.heard_at is not None:
            self.heard.append(now - tel.heard_at)
        time.sleep(self.cost_s + self.stall_s)
        self.stall_s = 0.0
        self.events.append(("tick", self.name))

    def report(self) -> None:
        fix = self.link.telemetry().fix
        self.reports.append((time.monotonic(), -1.0 if fix is None else fix.received_at))
        self.events.append(("report", self.name))

    def begin_stop(self) -> None:
        self.stop_asked_at = len(self.ticks)

    @property
    def stopped(self) -> bool:
        return self.stop_asked_at is not None and len(self.ticks) >= self.stop_asked_at + 5

    def close(self) -> None:
        self.closed = True
        self.link.close()


def _within_rate(ticks: list[tuple[float, float]], spacing_s: float) -> bool:
    """The loop kept its ticks ``spacing_s`` apart, judged robustly from the times the
    recorder took (each a little after the loop's decision, by up to 20 ms on a loaded
    machine): no more ticks than the span allows, and the median gap at least 80 % of it."""
    times = [t for t, _ in ticks]
    gaps = [b - a for a, b in pairwise(times)]
    return (len(times) <= (times[-1] - times[0] + 0.02) / spacing_s + 1
            and statistics.median(gaps) >= 0.8 * spacing_s)


def _link(port: int) -> MavlinkLink:
    link = MavlinkLink(MavlinkSettings(url=f"udpin:127.0.0.1:{port}"))
    link.connect(receive_thread=False)
    return link


@pytest.fixture
def running() -> Iterator[Callable[[list[Recorder]], threading.Event]]:
    """``running(recorders)``: the loop on its own thread; stopped and joined at the end."""
    started: list[tuple[threading.Event, threading.Thread]] = []

    def start(recorders: list[Recorder]) -> threading.Event:
        stop = threading.Event()
        thread = threading.Thread(target=run_companions, args=(recorders, stop), daemon=True)
        thread.start()
        started.append((stop, thread))
        return stop

    try:
        yield start
    finally:
        for stop, thread in started:
            stop.set()
            thread.join(10.0)
            assert not thread.is_alive()


def test_one_thread_ticks_each_companion_on_its_positions(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    fleet = fleets(3)
    recorders = [Recorder(_link(fleet.base_port + i)) for i in range(3)]
    stop = running(recorders)
    wait_for(lambda: all(r.link.telemetry().fix is not None for r in recorders), 10.0)
    time.sleep(2.0)
    stop.set()
    wait_for(lambda: all(r.closed for r in recorders), 10.0)
    for r in recorders:
        on_fix = [(t, fix) for t, fix in r.ticks if fix > 0]
        new = {fix for _, fix in on_fix}
        # every position ticked once (the mock's come at 50 Hz), right after it came
        assert len(new) >= 0.9 * len(on_fix) > 60
        first_on: dict[float, float] = {}
        for t, fix in on_fix:
            first_on.setdefault(fix, t)
        # (a loop that ticked on its deadline only would be 15 ms late on the median)
        assert statistics.median(t - fix for fix, t in first_on.items()) < 0.010
        assert _within_rate(r.ticks, EARLIEST)
        # stopped: the loop ticked it until it said so, then closed it
        assert r.stop_asked_at is not None and len(r.ticks) >= r.stop_asked_at + 5


def test_a_late_loop_catches_up_with_the_stream(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """Ticks slower than the autopilot's stream (a loaded host): each still flies on the
    newest position, not on a backlog that grows."""
    fleet = fleets(2)
    recorders = [Recorder(_link(fleet.base_port + i), cost_s=0.02) for i in range(2)]
    running(recorders)
    wait_for(lambda: all(len(r.ages) > 100 for r in recorders), 20.0)
    for r in recorders:
        late = r.ages[50:]  # one read per wake-up: over a second behind by now, and growing
        assert statistics.median(late) < 0.1 and max(late) < 0.5, late


def test_a_stalled_tick_does_not_make_the_next_companion_judge_stale_reads(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """One companion's tick stalls 2 s (longer than a link is given before it counts as
    lost): the next in the same loop still sees its autopilot as just heard."""
    fleet = fleets(2)
    first, second = (Recorder(_link(fleet.base_port + i)) for i in range(2))
    running([first, second])
    wait_for(lambda: len(second.heard) > 20, 10.0)
    before = len(second.heard)
    first.stall_s = 2.0
    wait_for(lambda: len(second.heard) > before + 20, 10.0)
    after_stall = second.heard[before:]
    assert max(after_stall) < 0.2, max(after_stall)


def test_a_companion_ticks_on_the_position_that_came_during_the_ticks_before_it(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """The first companion's ticks take 45 ms (two of the autopilots' 20 ms periods): the
    second, ticked after it in the same round, flies on a position read after the first's
    tick began, not on the round's read before it (its detections are paired with it)."""
    fleet = fleets(2)
    first = Recorder(_link(fleet.base_port), cost_s=0.045)
    second = Recorder(_link(fleet.base_port + 1))
    running([first, second])
    wait_for(lambda: len(second.ticks) > 40, 20.0)
    starts = [t for t, _ in first.ticks]
    fresher = judged = 0
    for t, read_at in second.ticks[5:]:
        before = [s for s in starts if s < t]
        if not before or read_at < 0:
            continue
        judged += 1
        fresher += read_at > before[-1]  # read after the first's latest tick began
    assert judged > 20
    assert fresher >= 0.8 * judged, (fresher, judged)


def test_the_reports_wait_for_every_tick_of_the_round(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """Three companions whose positions come together: each round ticks them, then has them
    report (detections, status), so that none's tick waits for another's report; every tick
    is followed by its companion's report before its next tick."""
    fleet = fleets(3)
    events: list[tuple[str, int]] = []
    recorders = [Recorder(_link(fleet.base_port + i), events=events, name=i)
                 for i in range(3)]
    stop = running(recorders)
    wait_for(lambda: all(len(r.reports) > 100 for r in recorders), 20.0)
    stop.set()
    wait_for(lambda: all(r.closed for r in recorders), 10.0)
    rounds: list[tuple[list[int], list[int]]] = []  # (ticked, reported) in order
    for kind, name in events:
        if kind == "tick" and (not rounds or rounds[-1][1]):
            rounds.append(([], []))
        rounds[-1][0 if kind == "tick" else 1].append(name)
    assert all(ticked == reported for ticked, reported in rounds), rounds[:10]
    # the loop wakes on the first position readable, so some rounds tick one companion
    # (half of them, seen idle); a loop reporting within each tick would have none of two
    together = sum(len(ticked) > 1 for ticked, _ in rounds)
    assert together >= 0.1 * len(rounds), (together, len(rounds))


def test_a_report_has_the_position_that_came_during_the_round(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """The second companion's ticks take 45 ms: the first, reporting after it, reads its
    own link first, so its detections are paired with the fixes that came meanwhile."""
    fleet = fleets(2)
    first = Recorder(_link(fleet.base_port))
    second = Recorder(_link(fleet.base_port + 1), cost_s=0.045)
    running([first, second])
    wait_for(lambda: len(first.reports) > 40, 20.0)
    pairs = [(tick, report) for (_, tick), (_, report)
             in zip(first.ticks[5:40], first.reports[5:40], strict=True) if tick > 0]
    newer = sum(report > tick for tick, report in pairs)
    assert len(pairs) > 20
    assert newer >= 0.8 * len(pairs), (newer, len(pairs))


def test_a_link_that_reads_on_its_own_thread_is_refused() -> None:
    link = MavlinkLink(MavlinkSettings(url=f"udpin:127.0.0.1:{free_port_block(1)}"))
    link.connect()  # its own receive thread: two readers of one socket would race
    recorder = Recorder(link)
    try:
        with pytest.raises(LinkError, match="receive_thread=False"):
            run_companions([recorder], threading.Event())
        assert recorder.closed  # the loop failed, and still closed what it ran
    finally:
        link.close()


def test_a_link_the_loop_reads_refuses_to_be_waited_on() -> None:
    link = _link(free_port_block(1))  # receive_thread=False: nothing else reads it
    try:
        with pytest.raises(LinkError, match="caller's loop"):
            link.wait_for_position(-1.0, 0.1)
    finally:
        link.close()


def test_a_silent_link_ticks_every_one_and_a_half_periods(
    running: Callable[[list[Recorder]], threading.Event]
) -> None:
    r = Recorder(_link(free_port_block(1)))  # nobody sends to it
    running([r])
    wait_for(lambda: len(r.ticks) >= 30, 5.0)
    gaps = [b[0] - a[0] for a, b in pairwise(r.ticks)]
    assert all(fix < 0 for _, fix in r.ticks)
    assert _within_rate(r.ticks, LATEST)
    assert statistics.median(gaps) < LATEST + 0.010  # not the loop's longest wait


def test_a_burst_of_positions_cannot_speed_the_ticks_up(
    running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """An autopilot streaming positions at 500 Hz: the loop ticks at most every quarter
    period, on the newest."""
    port = free_port_block(1)
    r = Recorder(_link(port))
    running([r])
    autopilot = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sender.sendto(autopilot.heartbeat_encode(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 0).pack(autopilot),
            ("127.0.0.1", port))
        end = time.monotonic() + 1.0
        k = 0
        while time.monotonic() < end:
            position = autopilot.global_position_int_encode(
                2 * k, 473977418, 85455938, 488000, 0, 0, 0, 0, 65535)
            sender.sendto(position.pack(autopilot), ("127.0.0.1", port))
            k += 1
            time.sleep(0.002)
    finally:
        sender.close()
    ticked = [(t, fix) for t, fix in r.ticks if fix > 0]
    assert len(ticked) > 20
    assert _within_rate(ticked, EARLIEST)  # one tick per position: 2.5 times more


def test_a_descriptor_the_selector_refuses_is_logged_once_and_tried_again(
    running: Callable[[list[Recorder]], threading.Event], caplog: pytest.LogCaptureFixture
) -> None:
    """A link whose descriptor cannot be waited on (no such open file, here): the loop still
    ticks it every 1.5 periods, tries the descriptor again every round, and says so once
    (it said so every round, tens of lines a second)."""
    fd = 999_999  # no such open file: epoll refuses it (EBADF)

    class Unwaitable(MavlinkLink):
        def descriptor(self) -> tuple[int, int] | None:
            return (fd, 1)

    link = Unwaitable(MavlinkSettings(url=f"udpin:127.0.0.1:{free_port_block(1)}"))
    link.connect(receive_thread=False)
    r = Recorder(link)
    with caplog.at_level("WARNING", logger="companion.loop"):
        running([r])
        wait_for(lambda: len(r.ticks) >= 30, 5.0)
    said = [m for m in caplog.messages if "cannot wait on" in m]
    assert len(said) == 1, said
    assert _within_rate(r.ticks, LATEST)


def test_a_companion_alone_reads_its_link_once_a_round(
    fleets: FleetFactory, running: Callable[[list[Recorder]], threading.Event]
) -> None:
    """A companion alone in its rounds (an aircraft's daemon), whose ticks take 3 ms (over
    ``FRESHEN_S``): its report follows its tick with no read of the link between them, which
    would find the socket empty; its ticks still come on its positions."""
    fleet = fleets(1)
    events: list[tuple[str, int]] = []
    recorder = Recorder(_link(fleet.base_port), cost_s=0.003, events=events)
    link_read = recorder.link.read

    def read() -> bool:
        events.append(("read", 0))
        return link_read()

    recorder.link.read = read  # type: ignore[method-assign]
    running([recorder])
    wait_for(lambda: len(recorder.reports) > 60, 20.0)
    between = sum(1 for (a, _), (b, _) in pairwise(events[:-1]) if a == "tick" and b == "read")
    ticks = sum(1 for kind, _ in events if kind == "tick")
    assert ticks > 60
    assert between == 0, (between, ticks)
    assert sum(fix > 0 for _, fix in recorder.ticks) >= 0.9 * len(recorder.ticks)
