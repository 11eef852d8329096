"""Supervision on a virtual clock: who left the formation, when it is said, and when not."""

from __future__ import annotations

from dataclasses import replace

from gcs.fleet import UavRecord
from gcs.mission import Phase, UavView
from gcs.summary import MissionSummary
from gcs.supervision import Observed, OwnWays, SupervisionSettings, Supervisor
from protocol.messages import Lifecycle, UavStatus

S = SupervisionSettings(slot_error_bound_m=3.0, slot_error_for_s=1.0, settle_s=5.0)


def flying(uid: int, error: float = 0.3, lifecycle: Lifecycle = Lifecycle.IN_FORMATION,
           mode: str = "offboard", online: bool = True) -> Observed:
    view = UavView(uav_id=uid, online=online, lifecycle=lifecycle, armed=True, landed=False,
                   at_altitude=True, slot_error_m=error)
    return Observed(view, mode)


def test_a_formation_that_holds_is_never_reported() -> None:
    sup = Supervisor(S)
    for k in range(200):
        t = 0.1 * k
        phase = Phase.FORMATION if t < 10 else Phase.TRACK
        assert sup.observe(t, phase, (1, 2), {1: flying(1, 2.9), 2: flying(2)}) == []
    assert sup.departures == [] and sup.out == frozenset()


def test_landing_without_the_grounds_word_is_reported_on_the_first_tick() -> None:
    sup = Supervisor(S)
    sup.observe(0.0, Phase.TRACK, (1, 2), {1: flying(1), 2: flying(2)})
    t_left = 20.0
    sup.observe(t_left - 0.1, Phase.TRACK, (1, 2), {1: flying(1), 2: flying(2)})
    deps = sup.observe(t_left, Phase.TRACK, (1, 2),
                       {1: flying(1), 2: flying(2, lifecycle=Lifecycle.LANDING, mode="land")})
    assert [(d.uav_id, d.t) for d in deps] == [(2, t_left)]
    assert "lifecycle landing" in deps[0].why and "in_formation" in deps[0].why
    assert "without the ground's word" in deps[0].text
    # said once while it lasts; its end is said once
    assert sup.observe(21.0, Phase.TRACK, (1, 2),
                       {1: flying(1), 2: flying(2, lifecycle=Lifecycle.LANDED)}) == []
    back = sup.observe(30.0, Phase.TRACK, (1, 2), {1: flying(1), 2: flying(2)})
    assert [(d.uav_id, d.back_at) for d in back] == [(2, 30.0)]
    assert len(sup.departures) == 1 and sup.out == frozenset()


def test_a_phase_change_gives_the_uavs_time_to_follow() -> None:
    sup = Supervisor(S)
    # start of the formation phase: holding, mode hold, while they switch
    for k in range(50):
        assert sup.observe(0.1 * k, Phase.FORMATION, (1,),
                           {1: flying(1, 20.0, Lifecycle.HOLDING, "hold")}) == []
    deps = sup.observe(5.0, Phase.FORMATION, (1,), {1: flying(1, 20.0, Lifecycle.HOLDING,
                                                               "hold")})
    assert len(deps) == 1 and "holding" in deps[0].why


def test_offboard_not_granted_is_a_departure_after_the_settling_time() -> None:
    sup = Supervisor(S)
    assert sup.observe(0.0, Phase.FORMATION, (1,), {1: flying(1, mode="hold")}) == []
    assert sup.observe(4.9, Phase.FORMATION, (1,), {1: flying(1, mode="hold")}) == []
    deps = sup.observe(5.0, Phase.FORMATION, (1,), {1: flying(1, mode="hold")})
    assert len(deps) == 1 and "autopilot mode hold" in deps[0].why


def test_slot_error_counts_only_above_the_bound_for_the_time_set() -> None:
    sup = Supervisor(S)
    sup.observe(0.0, Phase.TRACK, (1,), {1: flying(1)})
    assert sup.observe(10.0, Phase.TRACK, (1,), {1: flying(1, 3.5)}) == []
    assert sup.observe(10.5, Phase.TRACK, (1,), {1: flying(1, 0.5)}) == []  # a gust
    assert sup.observe(11.0, Phase.TRACK, (1,), {1: flying(1, 3.5)}) == []
    assert sup.observe(11.9, Phase.TRACK, (1,), {1: flying(1, 4.0)}) == []
    deps = sup.observe(12.0, Phase.TRACK, (1,), {1: flying(1, 4.2)})
    assert len(deps) == 1 and "slot error 4.2 m above 3.0 m for 1.0 s" in deps[0].why
    # while forming, the slot error is large by design: not supervised
    sup2 = Supervisor(S)
    for k in range(100):
        assert sup2.observe(0.1 * k, Phase.FORMATION, (1,), {1: flying(1, 30.0)}) == []


def test_silence_is_a_departure_at_once_even_while_settling() -> None:
    sup = Supervisor(S)
    assert sup.observe(0.0, Phase.TRACK, (1, 2), {1: flying(1), 2: flying(2)}) == []
    deps = sup.observe(0.1, Phase.TRACK, (1, 2), {1: flying(1), 2: flying(2, online=False)})
    assert [d.uav_id for d in deps] == [2] and "silent" in deps[0].why
    deps = sup.observe(0.2, Phase.TRACK, (1, 2), {1: flying(1)})  # not even in the registry
    assert deps == []  # the same departure, not a new one


def test_a_uav_never_heard_is_silent_only_after_the_settling_time() -> None:
    """A ground service that just took a mission over has not heard every UAV yet."""
    sup = Supervisor(S)
    assert sup.observe(0.0, Phase.TRACK, (1, 2), {1: flying(1)}) == []
    assert sup.observe(4.9, Phase.TRACK, (1, 2), {1: flying(1)}) == []
    deps = sup.observe(5.0, Phase.TRACK, (1, 2), {1: flying(1)})
    assert [d.uav_id for d in deps] == [2] and "silent" in deps[0].why


def test_the_grounds_own_word_is_no_departure() -> None:
    sup = Supervisor(S)
    sup.observe(0.0, Phase.TRACK, (1,), {1: flying(1)})
    # the ground said land: the landing phase is not supervised
    for k in range(100):
        assert sup.observe(10 + 0.1 * k, Phase.LAND, (1,),
                           {1: flying(1, 50.0, Lifecycle.LANDING, "land")}) == []
    # the operator said hold: the UAVs get settle_s to hold, and holding is then right
    assert sup.observe(30.0, Phase.HOLD, (1,), {1: flying(1, 0.3)}) == []
    assert sup.observe(33.0, Phase.HOLD, (1,), {1: flying(1, 0.3, Lifecycle.HOLDING,
                                                              "hold")}) == []
    assert sup.observe(40.0, Phase.HOLD, (1,), {1: flying(1, 0.3, Lifecycle.HOLDING,
                                                              "hold")}) == []
    assert sup.departures == []


def test_the_summary_fails_a_mission_whose_formation_dissolved() -> None:
    ok = MissionSummary(outcome="success")
    assert ok.reasons() == []
    left = MissionSummary(outcome="success",
                          left_formation=["t+40.0 s UAV 2 left the formation ..."])
    assert len(left.reasons()) == 1 and "UAV 2" in left.reasons()[0]
    failed = MissionSummary(outcome="failed", failure="planning failed: Alg. 1 chose 1 UAV")
    assert failed.reasons() == ["planning failed: Alg. 1 chose 1 UAV"]


def test_forming_to_tracking_asks_nothing_new_so_gives_no_settling_time() -> None:
    sup = Supervisor(S)
    sup.observe(0.0, Phase.FORMATION, (1,), {1: flying(1)})
    sup.observe(10.0, Phase.TRACK, (1,), {1: flying(1)})
    deps = sup.observe(10.1, Phase.TRACK, (1,), {1: flying(1, mode="hold")})
    assert len(deps) == 1 and "mode hold" in deps[0].why


def test_a_uav_whose_autopilot_refused_the_formation_is_not_told_to_rejoin_again() -> None:
    from gcs.mission import MissionMachine, MissionSettings, OperatorWord, SendCommand
    from protocol.messages import CommandKind

    m = MissionMachine(MissionSettings(uavs_expected=2, rejoin_interval_s=2.0), started=0.0)
    m.uav_ids, m.phase, m.since = (1, 2), Phase.TRACK, 0.0
    holding = {i: UavView(uav_id=i, online=True, lifecycle=Lifecycle.HOLDING, armed=True,
                          landed=False, at_altitude=True) for i in (1, 2)}
    assert m.step(10.0, holding) == [SendCommand(CommandKind.START_FORMATION, 1),
                                     SendCommand(CommandKind.START_FORMATION, 2)]
    m.no_rejoin.add(2)  # the service saw its start_formation FAILED (autopilot refused)
    assert m.step(12.0, holding) == [SendCommand(CommandKind.START_FORMATION, 1)]
    m.operator(13.0, OperatorWord.HOLD)
    resumed = m.operator(14.0, OperatorWord.RESUME)  # the operator's word asks everyone again
    assert SendCommand(CommandKind.START_FORMATION, 2) in resumed and not m.no_rejoin


def test_only_a_mission_flying_its_plan_is_taken_over() -> None:
    from companion.testing import make_plan
    from gcs.missionlog import LogKind, LogRecord
    from gcs.resume import resume_point

    plan = {"plan": make_plan([(2.0, 0.0, 4.0)], [3]).model_dump(mode="json")}

    def log(*phases: str) -> list[LogRecord]:
        out = [LogRecord(0.0, LogKind.PLAN, plan)]
        out += [LogRecord(1.0 + k, LogKind.EVENT, {"phase": p, "reason": "r"})
                for k, p in enumerate(phases)]
        return out

    hold = resume_point(log("connect", "formation", "hold"))
    assert hold is not None and hold.phase is Phase.HOLD and hold.uav_ids == (3,)
    assert not hold.converged
    assert resume_point(log("connect", "formation", "track", "land")) is None
    assert resume_point(log("connect", "plan", "arm")) is None
    assert resume_point(log("connect", "formation", "track", "done")) is None
    assert resume_point(log("connect", "formation")[1:]) is None  # no plan in the log


def test_a_state_stream_that_stops_is_silence_after_a_second() -> None:
    """A partitioned UAV's status goes stale only after the 3 s status timeout; its 50 Hz
    states say it after silent_after_s (1 s), inside issue 12's 2 s."""
    sup = Supervisor(S)

    def aged(uid: int, age: float | None) -> Observed:
        return replace(flying(uid), state_age_s=age)

    assert sup.observe(0.0, Phase.TRACK, (1, 2), {1: aged(1, 0.02), 2: aged(2, 0.02)}) == []
    assert sup.observe(0.9, Phase.TRACK, (1, 2), {1: aged(1, 0.02), 2: aged(2, 0.9)}) == []
    deps = sup.observe(1.1, Phase.TRACK, (1, 2), {1: aged(1, 0.02), 2: aged(2, 1.1)})
    assert [d.uav_id for d in deps] == [2] and "no state for 1.1 s" in deps[0].why
    back = sup.observe(1.2, Phase.TRACK, (1, 2), {1: aged(1, 0.02), 2: aged(2, 0.02)})
    assert [d.back_at for d in back] == [1.2]
    # a registry that has heard no state yet says nothing of it
    assert sup.observe(1.3, Phase.TRACK, (1, 2), {1: aged(1, None), 2: aged(2, None)}) == []


def record(uid: int, **counters: int) -> UavRecord:
    return UavRecord(uav_id=uid, status=UavStatus(
        uav_id=uid, lifecycle=Lifecycle.HOLDING, mode="hold", armed=True, link_age_s=0.1,
        counters=counters))


def test_a_companions_own_relocation_is_told_once_per_rise() -> None:
    ways = OwnWays()
    assert ways.observe({1: record(1), 2: record(2, land_column_blocked=1)}) == []
    told = ways.observe({1: record(1, column_relocations=1), 2: record(2)})
    assert len(told) == 1 and told[0].startswith("UAV 1: its column was blocked")
    assert "column_relocations 1" in told[0]
    assert ways.observe({1: record(1, column_relocations=1)}) == []  # said once
    assert len(ways.observe({1: record(1, column_relocations=2)})) == 1  # again: said again
    assert ways.observe({1: UavRecord(uav_id=1)}) == []  # no status: nothing


def test_a_ground_that_starts_late_still_tells_a_relocation_already_made() -> None:
    assert len(OwnWays().observe({3: record(3, column_relocations=1)})) == 1
