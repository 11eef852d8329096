"""The ground service's supervision over real Zenoh: a UAV that lands in the tracking phase
without the ground's word is a notice within 2 s (issue 12), in the log and the summary."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from companion.testing import KEYS, Network
from companion.wire import MissionWire
from gcs.mission import Phase
from gcs.missionlog import MissionLog, read_log
from gcs.service import GroundService
from gcs.settings import GroundSettings
from gcs.summary import summarize
from gcs.supervision import SupervisionSettings
from protocol.keys import GCS, uav_sender
from protocol.messages import Lifecycle, UavState, UavStatus
from protocol.testing import wait_for

REPORT_WITHIN_S = 2.0  # issue 12's target


class FakeUav:
    """A companion's wire (the real one) publishing the status a test scripts, at 5 Hz."""

    def __init__(self, network: Network, uav_id: int) -> None:
        self.wire = MissionWire(network.client(uav_sender(uav_id)), uav_id)
        self.uav_id = uav_id
        self.lifecycle, self.mode, self.armed = Lifecycle.IN_FORMATION, "offboard", True
        self.x: float | None = None  # where it says it is (x, 0, z), with its status
        self.z = 10.0
        self.counters: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def publish(self) -> None:
        self.wire.publish_status(UavStatus(
            uav_id=self.uav_id, lifecycle=self.lifecycle, mode=self.mode, armed=self.armed,
            link_age_s=0.01, counters=self.counters))
        if self.x is not None:
            self.wire.publish_state(UavState(
                uav_id=self.uav_id, position=(self.x, 0.0, self.z), velocity=(0.0, 0.0, 0.0),
                yaw=0.0, stamp=self.wire.clock()))

    def _loop(self) -> None:
        while not self._stop.wait(0.05):
            self.publish()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.wire.close()


def ground(network: Network, tmp_path: Path, **sections: Any) -> tuple[GroundService, MissionLog]:
    """A ground service on ``network`` logging to ``tmp_path``, with settings ``sections``."""
    settings = GroundSettings(mission=KEYS.mission, key_root=KEYS.root,
                              zenoh=network.client_settings, **sections)
    mlog = MissionLog(tmp_path / "mission.jsonl")
    return GroundService(settings, network.client(GCS), mlog), mlog


def test_a_uav_that_lands_while_tracking_is_reported_within_2_s(
    network: Network, tmp_path: Path
) -> None:
    service, mlog = ground(network, tmp_path, supervision=SupervisionSettings(settle_s=0.5))
    settings = service.settings
    uavs = [FakeUav(network, 1), FakeUav(network, 2)]
    try:
        service.start()
        period = 1.0 / settings.loop_hz

        def tick() -> None:
            service.tick()
            time.sleep(period)

        wait_for(lambda: all(service.fleet.is_online(r, time.time())
                             for r in service.fleet.snapshot().values())
                 and len(service.fleet.snapshot()) == 2, 15.0, every=tick)
        # the mission is tracking with these two (how it got there is the machine's tests')
        m = service.machine
        m.uav_ids, m.phase, m.since = (1, 2), Phase.TRACK, time.time()
        for _ in range(20):
            tick()
        assert service.supervisor.departures == []
        uavs[1].lifecycle, uavs[1].mode = Lifecycle.LANDING, "land"
        uavs[1].publish()
        left_at = time.monotonic()
        wait_for(lambda: service.supervisor.out, 2 * REPORT_WITHIN_S, every=tick)
        took = time.monotonic() - left_at
        assert took < REPORT_WITHIN_S
        notice = service.notices[-1].reason
        assert notice.startswith("UAV 2 left the formation without the ground's word")
        assert "lifecycle landing" in notice
    finally:
        service.close()
        for u in uavs:
            u.close()
        mlog.close()
    summary = summarize(read_log(mlog.path))
    assert len(summary.left_formation) == 1 and "UAV 2" in summary.left_formation[0]
    assert any("UAV 2 left the formation" in r for r in summary.reasons())


def test_a_uavs_own_way_to_a_clear_column_is_told_to_the_operator(
    network: Network, tmp_path: Path
) -> None:
    """Home from a return, its land blocked by a UAV landed beside its launch point, a
    companion flies to a clear column of its own (companion.landing): the ground did not ask
    for it and is told, from the companion's status counters."""
    service, mlog = ground(network, tmp_path)
    settings = service.settings
    uav = FakeUav(network, 4)
    try:
        service.start()

        def tick() -> None:
            service.tick()
            time.sleep(1.0 / settings.loop_hz)

        wait_for(lambda: 4 in service.fleet.snapshot(), 15.0, every=tick)
        for _ in range(5):
            tick()
        assert not any("clear column" in n.reason for n in service.notices)
        uav.counters = {"land_column_blocked": 1, "column_relocations": 1}
        wait_for(lambda: any("clear column" in n.reason for n in service.notices), 5.0,
                 every=tick)
        told = [n.reason for n in service.notices if "clear column" in n.reason]
        assert len(told) == 1 and told[0].startswith("UAV 4: its column was blocked")
    finally:
        service.close()
        uav.close()
        mlog.close()
    assert any("UAV 4: its column was blocked" in r.body.get("reason", "")
               for r in read_log(mlog.path) if r.kind == "notice")


def test_a_restarted_ground_service_takes_the_mission_over_from_its_log(
    network: Network, tmp_path: Path
) -> None:
    """The log of a service that died 20 s into tracking: the new one serves the same plan,
    carries on tracking, re-plans nothing, and tells only the UAV that fell back to hold to
    rejoin (with the plan's id); the one still in formation is left alone."""
    from companion.testing import make_plan
    from gcs.missionlog import LogKind
    from gcs.resume import resume_point
    from protocol.messages import CommandKind, PlanMessage

    plan = make_plan([(2.0, 0.0, 4.0), (-2.0, 0.0, 4.0)], [1, 2], plan_id="flown")
    t0 = time.time() - 60.0
    with MissionLog(tmp_path / "before.jsonl") as old:
        old.write(t0, LogKind.EVENT, {"phase": "connect", "reason": "mission started"})
        old.write(t0 + 1, LogKind.PLAN, PlanMessage(plan=plan))
        old.write(t0 + 30, LogKind.EVENT, {"phase": "track",
                                           "reason": "every UAV within 0.5 m of its slot"})
        old.write(t0 + 50, LogKind.NOTICE, {"phase": "track", "reason": "the last record"})
    point = resume_point(read_log(tmp_path / "before.jsonl"))
    assert point is not None and point.phase is Phase.TRACK and point.uav_ids == (1, 2)
    assert point.elapsed_s == 20.0 and point.converged

    service, mlog = ground(network, tmp_path)
    settings = service.settings
    uavs = [FakeUav(network, 1), FakeUav(network, 2)]
    uavs[1].lifecycle, uavs[1].mode = Lifecycle.HOLDING, "hold"  # its ground-lost failsafe
    sent: list[tuple[CommandKind, int | None, str | None]] = []
    try:
        service.start()
        service.resume_from(point)
        fetched = network.client(None).fetch(KEYS.plan, PlanMessage, 10.0)
        assert fetched is not None and fetched.body.plan.plan_id == "flown"  # served at once
        assert service.phase is Phase.CONNECT  # until its UAVs are heard
        wait_for(lambda: service.phase is Phase.TRACK, 10.0,
                 every=lambda: (service.tick(), time.sleep(0.1)))
        assert service.machine.uav_ids == (1, 2) and service.machine.members == (1, 2)
        assert time.time() - service.machine.since >= 20.0
        real_send = service.send

        def spy(kind: CommandKind, uav_id: int | None, altitude_m: float | None = None):  # type: ignore[no-untyped-def]
            cmd = real_send(kind, uav_id, altitude_m)
            sent.append((kind, uav_id, cmd.plan_id))
            return cmd

        service.send = spy  # type: ignore[method-assign]

        def tick() -> None:
            service.tick()
            time.sleep(1.0 / settings.loop_hz)

        wait_for(lambda: sent, 15.0, every=tick)
        for _ in range(10):
            tick()
        assert set(sent) == {(CommandKind.START_FORMATION, 2, "flown")}
        assert service.plan is not None and service.plan.plan_id == "flown"
        assert not any("already armed" in n.reason for n in service.notices)
    finally:
        service.close()
        for u in uavs:
            u.close()
        mlog.close()


def test_two_uavs_closer_than_d_sep_are_told_at_once_and_when_apart_again(
    network: Network, tmp_path: Path
) -> None:
    service, mlog = ground(network, tmp_path)
    settings = service.settings
    uavs = [FakeUav(network, 1), FakeUav(network, 2)]
    uavs[0].x, uavs[1].x = 0.0, 5.0
    period = 1.0 / settings.loop_hz

    def tick() -> None:
        service.tick()
        time.sleep(period)

    def told(text: str) -> bool:
        return any(text in n.reason for n in service.notices)

    try:
        service.start()
        wait_for(lambda: all(r.state is not None for r in service.fleet.snapshot().values())
                 and len(service.fleet.snapshot()) == 2, 15.0, every=tick)
        for _ in range(5):
            tick()
        assert not told("apart")  # 5 m: nothing to tell
        uavs[1].x = 1.2
        close_at = time.monotonic()
        wait_for(lambda: told("UAVs 1 and 2 are 1.20 m apart (d_sep 2 m)"), 2.0, every=tick)
        assert time.monotonic() - close_at < 1.0
        uavs[1].x = 2.2  # over d_sep, within its 0.5 m clearance: the same breach
        for _ in range(5):
            tick()
        uavs[1].x = 6.0
        wait_for(lambda: told("UAVs 1 and 2 are apart again"), 2.0, every=tick)
    finally:
        service.close()
        for u in uavs:
            u.close()
        mlog.close()
    notices = [n.reason for n in service.notices if "UAVs 1 and 2" in n.reason]
    assert len(notices) == 2 and "they came 1.20 m apart" in notices[1], notices
    assert sum("UAVs 1 and 2 are 1.20 m apart" in n for n in summarize(
        read_log(mlog.path)).notices) == 1


@pytest.mark.parametrize("refused", ["landing column blocked", "return column blocked"])
def test_a_uav_that_refuses_to_land_onto_another_is_known_to_the_mission(
    network: Network, tmp_path: Path, refused: str
) -> None:
    """A companion's refusal of a land because a UAV is below it in its column (or of a
    return, a UAV in its column: companion.control.column), of an operator's command the
    ground did not send: the mission counts it as held over, and a failure at the
    landing's timeout names it."""
    from protocol.messages import (
        LAND_COLUMN_BLOCKED,
        RETURN_COLUMN_BLOCKED,
        Ack,
        AckResult,
        new_command_id,
    )

    assert refused in (LAND_COLUMN_BLOCKED, RETURN_COLUMN_BLOCKED)

    service, mlog = ground(network, tmp_path)
    uav = FakeUav(network, 2)
    try:
        service.start()
        refusal = Ack(command_id=new_command_id(), uav_id=2, result=AckResult.REFUSED,
                      reason=f"{refused} by UAV 1 0.1 m across and 2.1 m below: "
                      "holding instead")

        def tick() -> None:
            uav.wire.publish_ack(refusal)
            service.tick()
            time.sleep(0.05)

        wait_for(lambda: service.machine.held_over == (2,), 10.0, every=tick)
    finally:
        service.close()
        uav.close()
        mlog.close()


def test_a_held_uav_is_given_a_clear_column_once_the_others_are_down(
    network: Network, tmp_path: Path
) -> None:
    """Landing, UAV 2 held 0.1 m across and 5 m over the landed UAV 1: the service
    publishes an anchored plan with UAV 2's slot at least the landing clearance across from
    UAV 1, at UAV 2's height, and tells UAV 2 to fly it."""
    from companion.testing import make_plan
    from protocol.messages import CommandKind

    service, mlog = ground(network, tmp_path)
    settings = service.settings
    uavs = [FakeUav(network, 1), FakeUav(network, 2)]
    uavs[0].lifecycle, uavs[0].mode, uavs[0].armed = Lifecycle.LANDED, "land", False
    uavs[0].x, uavs[0].z = 0.0, 0.0
    uavs[1].lifecycle, uavs[1].mode = Lifecycle.HOLDING, "hold"
    uavs[1].x, uavs[1].z = 0.1, 5.0
    try:
        service.start()

        def tick() -> None:
            service.tick()
            time.sleep(0.05)

        def heard() -> bool:  # both online, with their statuses and states
            views = service.fleet.views(time.time(), None, None)
            return all(u in views and views[u].online and views[u].lifecycle is not None
                       and views[u].position is not None for u in (1, 2))

        wait_for(heard, 15.0, every=tick)
        m = service.machine
        service.plan = make_plan([(0.0, 0.0, 0.0), (0.1, 0.0, 5.0)], [1, 2], plan_id="flown")
        m.uav_ids = m.members = (1, 2)
        m.phase, m.since, m.held_over = Phase.LAND, time.time(), (2,)
        wait_for(lambda: service.plan is not None
                 and service.plan.plan_id == "flown-relocate", 15.0, every=tick)
        (slot,) = service.plan.slots
        clearance = settings.phases.landing.clearance_m
        assert service.plan.anchored and slot.uav_id == 2
        assert math.hypot(slot.offset[0], slot.offset[1]) >= clearance  # from UAV 1 at 0
        assert slot.offset[2] == 5.0
        wait_for(lambda: any(r.body.kind is CommandKind.START_FORMATION
                             for r in uavs[1].wire.commands.drain()), 5.0, every=tick)
    finally:
        service.close()
        for u in uavs:
            u.close()
        mlog.close()
