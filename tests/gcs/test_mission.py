"""The mission state machine on a virtual clock and a scripted fleet."""

from __future__ import annotations

from dataclasses import replace

import pytest

from gcs.mission import (
    MakePlan,
    MissionMachine,
    MissionSettings,
    OperatorWord,
    Phase,
    Relocate,
    Replan,
    SendCommand,
    SpreadToLand,
    UavView,
)
from infoswarm.config import load_settings
from infoswarm.errors import SettingsError
from protocol.messages import CommandKind, Lifecycle


def fleet(n: int, **kw: object) -> dict[int, UavView]:
    return {i: UavView(uav_id=i, online=True, **kw) for i in range(n)}  # type: ignore[arg-type]


def fly_to_track(m: MissionMachine, n: int = 3) -> float:
    t = 0.0
    assert m.step(t, fleet(n)) == [MakePlan(tuple(range(n)))]
    arms = m.plan_ready(t, tuple(range(n)))
    assert arms == [SendCommand(CommandKind.ARM, i) for i in range(n)]
    t += 1
    takeoff = m.step(t, fleet(n, armed=True, landed=False))
    assert {c.kind for c in takeoff if isinstance(c, SendCommand)} == {CommandKind.TAKEOFF}
    t += 5
    go = m.step(t, fleet(n, armed=True, landed=False, at_altitude=True))
    assert go == [SendCommand(CommandKind.START_FORMATION, i) for i in range(n)]
    t += 10
    m.step(t, fleet(n, armed=True, landed=False, lifecycle=Lifecycle.IN_FORMATION,
                    slot_error_m=0.3))
    assert m.phase is Phase.TRACK
    return t


def test_a_whole_mission() -> None:
    s = MissionSettings(uavs_expected=3, track_duration_s=30.0)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    assert m.converged and m.converged_at == t
    assert m.step(t + 29, fleet(3, armed=True, landed=False)) == []
    assert m.step(t + 30, fleet(3, armed=True, landed=False)) == [SpreadToLand()]
    assert m.phase is Phase.LAND
    # the formation's columns are apart already: the service says so, the land goes out
    assert m.spread_ready(t + 30, spreading=False) == [SendCommand(CommandKind.LAND)]
    m.step(t + 40, fleet(3, armed=False, landed=True))
    assert m.phase is Phase.DONE
    assert [e.phase for e in m.events] == [
        Phase.CONNECT, Phase.PLAN, Phase.ARM, Phase.TAKEOFF, Phase.FORMATION, Phase.TRACK,
        Phase.LAND, Phase.DONE,
    ]


def test_not_converging_is_reported_and_tracking_starts() -> None:
    s = MissionSettings(uavs_expected=2, formation_timeout_s=20.0)
    m = MissionMachine(s, started=0.0)
    m.step(0, fleet(2))
    m.plan_ready(0, (0, 1))
    m.step(1, fleet(2, armed=True, landed=False))
    m.step(2, fleet(2, armed=True, landed=False, at_altitude=True))
    far = fleet(2, armed=True, landed=False, lifecycle=Lifecycle.IN_FORMATION, slot_error_m=0.9)
    m.step(21, far)
    assert m.phase is Phase.FORMATION
    m.step(22, far)
    assert m.phase is Phase.TRACK and not m.converged
    assert "not reached" in m.events[-1].reason


def test_connect_timeout_flies_with_fewer_or_fails() -> None:
    s = MissionSettings(uavs_expected=6, uavs_min=2, connect_timeout_s=10.0)
    m = MissionMachine(s, started=0.0)
    assert m.step(5, fleet(3)) == []
    assert m.step(10, fleet(3)) == [MakePlan((0, 1, 2))]
    m2 = MissionMachine(s, started=0.0)
    assert m2.step(10, fleet(1)) == [SendCommand(CommandKind.LAND)]
    assert m2.phase is Phase.FAILED and "only 1 UAVs online" in (m2.failure or "")


def test_arm_timeout_fails_and_lands_everyone() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=2, arm_timeout_s=5.0), started=0.0)
    m.step(0, fleet(2))
    m.plan_ready(0, (0, 1))
    half = fleet(2, armed=True)
    half[1] = replace(half[1], armed=False)
    assert m.step(4, half) == []
    assert m.step(5, half) == [SendCommand(CommandKind.LAND)]
    assert m.phase is Phase.FAILED and "[1] did not" in (m.failure or "")


def test_operator_hold_resume_abort() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    t = fly_to_track(m)
    assert m.operator(t, OperatorWord.HOLD) == [SendCommand(CommandKind.HOLD)]
    assert m.phase is Phase.HOLD
    resume = [SendCommand(CommandKind.START_FORMATION, i) for i in range(3)]
    assert m.operator(t + 1, OperatorWord.RESUME) == resume
    assert m.phase is Phase.FORMATION
    assert m.operator(t + 2, OperatorWord.ABORT) == [SendCommand(CommandKind.ABORT)]
    assert m.phase is Phase.LAND and m.aborted
    m.step(t + 3, fleet(3, landed=True))
    assert m.phase is Phase.DONE
    assert m.operator(t + 4, OperatorWord.LAND) == []
    assert "ended" in m.notices[-1].reason


def test_operator_words_that_do_not_apply_are_refused() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    assert m.operator(0, OperatorWord.HOLD) == []
    assert m.phase is Phase.CONNECT
    assert m.operator(0, OperatorWord.ABORT) == []
    assert m.phase is Phase.DONE and m.aborted


def test_a_lost_uav_is_reported_and_told_to_rejoin_when_back() -> None:
    s = MissionSettings(uavs_expected=3, rejoin_interval_s=2.0)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    flying = fleet(3, armed=True, landed=False, lifecycle=Lifecycle.IN_FORMATION,
                   slot_error_m=0.2)
    gone = dict(flying)
    gone[1] = replace(gone[1], online=False)
    assert m.step(t + 1, gone) == []
    assert m.lost == {1}
    assert "UAV 1 lost" in m.notices[-1].reason
    back = dict(flying)
    back[1] = replace(back[1], lifecycle=Lifecycle.HOLDING)
    assert m.step(t + 2, back) == [SendCommand(CommandKind.START_FORMATION, 1)]
    assert m.step(t + 3, back) == []  # rate limited
    assert m.step(t + 4, back) == [SendCommand(CommandKind.START_FORMATION, 1)]
    assert m.lost == frozenset()


def test_settings_refuse_min_above_expected() -> None:
    with pytest.raises(SettingsError, match="uavs_min = 7 must be <= uavs_expected = 6"):
        load_settings(MissionSettings, None, ["uavs_min=7"])


def test_a_restarted_service_does_not_recommand_a_flying_fleet() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=2), started=0.0)
    flying = fleet(2, armed=True, landed=False, lifecycle=Lifecycle.HOLDING)
    assert m.step(0, flying) == []
    assert m.step(100, flying) == []
    assert m.phase is Phase.CONNECT
    assert "already armed" in m.notices[-1].reason and len(m.notices) == 1
    assert m.step(101, fleet(2)) == [MakePlan((0, 1))]


def test_connect_waits_for_uavs_it_can_plan_for() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=2), started=0.0)
    assert m.step(0, fleet(2, plannable=False)) == []
    assert m.step(1, fleet(2)) == [MakePlan((0, 1))]


def flying(n: int, **kw: object) -> dict[int, UavView]:
    base: dict[str, object] = {"armed": True, "landed": False,
                               "lifecycle": Lifecycle.IN_FORMATION, "slot_error_m": 0.2}
    base.update(kw)
    return fleet(n, **base)


def test_a_uav_lost_in_flight_is_planned_out_and_back_in_with_hysteresis() -> None:
    s = MissionSettings(uavs_expected=3, track_duration_s=60.0,
                        replan={"back_after_s": 5.0, "min_interval_s": 10.0})  # type: ignore[arg-type]
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    gone = flying(3)
    gone[1] = replace(gone[1], online=False)
    assert m.step(t + 0.5, gone) == []  # first seen gone
    assert m.step(t + 1.0, gone) == []  # 0.5 s: a flapping link does not re-plan
    assert m.step(t + 1.5, gone) == [Replan((0, 2), "UAV 1 lost")]
    assert m.step(t + 1.6, gone) == []  # one re-plan at a time
    go = m.replan_ready(t + 1.7, (0, 2), "UAV 1 lost")
    assert go == [SendCommand(CommandKind.START_FORMATION, u) for u in (0, 2)]
    assert m.phase is Phase.FORMATION and m.uav_ids == (0, 2)
    m.step(t + 5, gone)
    assert m.phase is Phase.TRACK  # the two left converge
    back = flying(3)
    back[1] = replace(back[1], lifecycle=Lifecycle.HOLDING)
    assert m.step(t + 6, back) == []  # back, but not for long: and it is no longer ours
    assert m.step(t + 10, back) == []  # 4 s back: not yet (5 s)
    assert m.step(t + 11.7, back) == [Replan((0, 1, 2), "UAV 1 back")]
    m.replan_ready(t + 12, (0, 1, 2), "UAV 1 back")
    assert m.uav_ids == (0, 1, 2)


def test_tracking_time_adds_up_across_a_replan() -> None:
    s = MissionSettings(uavs_expected=2, track_duration_s=30.0)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m, n=2)
    gone = flying(2)
    gone[1] = replace(gone[1], online=False)
    m.step(t + 10, gone)
    assert m.step(t + 11, gone) == [Replan((0,), "UAV 1 lost")]
    m.replan_ready(t + 11, (0,), "UAV 1 lost")
    m.step(t + 15, gone)  # back in TRACK after 4 s of formation
    assert m.phase is Phase.TRACK
    assert m.step(t + 33.9, gone) == []
    assert m.step(t + 34.1, gone) == [SpreadToLand()]  # 11 + 19 s tracked


def test_a_replan_that_fails_keeps_the_formation() -> None:
    s = MissionSettings(uavs_expected=2)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m, n=2)
    assert m.replan_failed(t, "no target estimate") == []
    assert m.phase is Phase.TRACK and "re-planning failed" in m.notices[-1].reason


def test_replanning_can_be_turned_off() -> None:
    s = MissionSettings(uavs_expected=2, replan={"enabled": False})  # type: ignore[arg-type]
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m, n=2)
    gone = flying(2)
    gone[1] = replace(gone[1], online=False)
    m.step(t + 1, gone)
    assert m.step(t + 30, gone) == []


def test_a_flapping_link_never_churns_the_formation() -> None:
    s = MissionSettings(uavs_expected=3)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    up, down = flying(3), flying(3)
    down[2] = replace(down[2], online=False)
    for k in range(60):  # 0.4 s down, 0.4 s up, for 24 s
        intents = m.step(t + 0.2 * k, down if (k // 2) % 2 else up)
        assert not any(isinstance(i, Replan) for i in intents)
    assert m.uav_ids == (0, 1, 2)


def test_the_whole_plan_silent_at_once_is_no_loss() -> None:
    """The router restarted (fault matrix, row router): every UAV silent for 4 s, then one
    heard 0.1 s before the others; nobody is planned out (the first back alone would have
    been planned for, and the rest would have waited min_interval_s to rejoin)."""
    s = MissionSettings(uavs_expected=3)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    silent = {u: replace(v, online=False) for u, v in flying(3).items()}
    for k in range(40):
        assert not any(isinstance(i, Replan) for i in m.step(t + 0.1 * k, silent))
    first = dict(silent)
    first[0] = flying(3)[0]
    assert not any(isinstance(i, Replan) for i in m.step(t + 4.0, first))
    assert not any(isinstance(i, Replan) for i in m.step(t + 4.1, flying(3)))
    assert m.uav_ids == (0, 1, 2)
    # a UAV lost while the others are heard still leaves the plan after lost_after_s
    part = flying(3)
    part[2] = replace(part[2], online=False)
    m.step(t + 5.0, part)
    assert m.step(t + 6.1, part) == [Replan((0, 1), "UAV 2 lost")]


def _in_columns(n: int, error: float | None, **kw: object) -> dict[int, UavView]:
    return fleet(n, armed=True, landed=False, lifecycle=Lifecycle.IN_FORMATION,
                 slot_error_m=error, **kw)


def _spreading(s: MissionSettings) -> tuple[MissionMachine, float]:
    """Two UAVs tracked for ``s.track_duration_s`` (10 s), then flying the landing
    formation; the machine and the time the tracking began."""
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m, n=2)
    m.step(t + 10, _in_columns(2, 0.3))
    m.spread_ready(t + 10, spreading=True)
    return m, t


def test_the_land_waits_for_the_landing_columns() -> None:
    s = MissionSettings(uavs_expected=3, track_duration_s=30.0)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m)
    assert m.step(t + 30, _in_columns(3, 0.3)) == [SpreadToLand()]
    assert m.spread_ready(t + 30, spreading=True) == []
    assert any("spreading" in n.reason for n in m.notices)
    assert m.step(t + 31, _in_columns(3, 3.5)) == []  # on their way
    assert m.step(t + 35, _in_columns(3, 1.1)) == []  # one metre and a bit: not yet
    assert m.step(t + 36, _in_columns(3, 0.9)) == [SendCommand(CommandKind.LAND)]
    assert m.step(t + 37, _in_columns(3, 0.5)) == []  # the land is sent once
    # the land timeout runs from the land command, not from the spread's start
    m.step(t + 36 + s.land_timeout_s - 1, fleet(3, armed=True, landed=False))
    assert m.phase is Phase.LAND
    m.step(t + 36 + s.land_timeout_s + 1, fleet(3, armed=True, landed=False))
    assert m.phase is Phase.FAILED


def test_a_spread_that_takes_too_long_lands_anyway_and_says_so() -> None:
    s = MissionSettings(uavs_expected=2, track_duration_s=10.0)
    m, t = _spreading(s)
    limit = s.landing.timeout_s
    assert m.step(t + 10 + limit - 0.1, _in_columns(2, 2.0)) == []
    assert m.step(t + 10 + limit, _in_columns(2, 2.0)) == [SendCommand(CommandKind.LAND)]
    assert "not reached" in m.notices[-1].reason


def test_a_uav_that_cannot_fly_the_spread_lands_everyone_at_once() -> None:
    s = MissionSettings(uavs_expected=2, track_duration_s=10.0)
    m, t = _spreading(s)
    taken = _in_columns(2, 2.0)
    taken[1] = replace(taken[1], lifecycle=Lifecycle.FAILSAFE)  # a pilot has it, say
    assert m.step(t + 11, taken) == [SendCommand(CommandKind.LAND)]
    assert "not flying the landing formation" in m.notices[-1].reason


def test_a_holding_uav_is_told_to_join_the_spread() -> None:
    """The landing formation is flown about a fixed point (no target estimate needed): a
    UAV holding, in the target-lost failsafe say, is told to join it, again every
    rejoin_interval_s, and the land waits for it; one whose autopilot refused offboard
    for good cannot join: every UAV lands at once."""
    s = MissionSettings(uavs_expected=2, track_duration_s=10.0)
    m, t = _spreading(s)
    holding = _in_columns(2, 6.0)
    holding[1] = replace(holding[1], lifecycle=Lifecycle.HOLDING)
    assert m.step(t + 11, holding) == [SendCommand(CommandKind.START_FORMATION, 1)]
    assert m.step(t + 12, holding) == []
    assert m.step(t + 11 + s.rejoin_interval_s, holding) == [
        SendCommand(CommandKind.START_FORMATION, 1)]
    assert m.step(t + 16, _in_columns(2, 0.5)) == [SendCommand(CommandKind.LAND)]
    m2, t = _spreading(s)
    m2.no_rejoin.add(1)
    assert m2.step(t + 11, holding) == [SendCommand(CommandKind.LAND)]


def test_a_total_hold_lands_no_uav_onto_another() -> None:
    """Every UAV holding and none joining the landing formation in its time: the UAVs
    land from where they are, but one stacked over a lower one holds, the operator is
    told, and the mission fails saying so (the 48-UAV run that landed UAV 22 onto UAV 13,
    0.46 m)."""
    s = MissionSettings(uavs_expected=3, track_duration_s=10.0)
    m = MissionMachine(s, started=0.0)
    t = fly_to_track(m, n=3)
    m.step(t + 10, _in_columns(3, 0.3))
    m.spread_ready(t + 10, spreading=True)
    where = {0: (0.0, 0.0, 3.0), 1: (0.1, 0.0, 5.5), 2: (6.0, 0.0, 4.0)}
    holding = {i: replace(u, lifecycle=Lifecycle.HOLDING, position=where[i])
               for i, u in _in_columns(3, 2.0).items()}
    assert m.step(t + 11, holding) == [SendCommand(CommandKind.START_FORMATION, u)
                                       for u in (0, 1, 2)]
    end = t + 10 + s.landing.timeout_s
    assert m.step(end, holding) == [SendCommand(CommandKind.LAND, 0),
                                    SendCommand(CommandKind.HOLD, 1),
                                    SendCommand(CommandKind.LAND, 2)]
    assert "UAVs [1] hold instead of landing" in m.notices[-1].reason
    down = fleet(3, landed=True)
    down[1] = holding[1]
    assert m.step(end + 10, down) == [Relocate((1,))]  # the others down: to a clear column
    m.relocate_ready(end + 10, moved=False, why="none near")
    m.step(end + s.land_timeout_s + 1, down)
    assert m.phase is Phase.FAILED
    assert m.failure == "UAVs [1] held over a UAV below them, not landed"


def test_a_uav_that_refused_to_land_onto_another_is_named_in_the_failure() -> None:
    """A companion refused the land (a UAV below it in its column: it holds instead,
    companion.control.column); the others are down at the landing's timeout."""
    m = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    t = fly_to_track(m, n=3)
    m.operator(t + 1, OperatorWord.HOLD)
    assert m.operator(t + 2, OperatorWord.LAND) == [SendCommand(CommandKind.LAND)]
    m.held_by_companion(2)
    m.held_by_companion(2)  # the land re-sent, refused again
    down = fleet(3, landed=True)
    down[0] = replace(down[0], landed=False, armed=True)
    down[2] = replace(down[2], landed=False, armed=True, lifecycle=Lifecycle.HOLDING)
    m.step(t + 2 + m.settings.land_timeout_s + 1, down)
    assert m.phase is Phase.FAILED
    assert m.failure == ("UAVs [0] not seen landed and disarmed in time "
                         "(0: lifecycle unknown, armed); "
                         "UAVs [2] held over a UAV below them, not landed")


def test_a_return_that_times_out_says_what_each_uav_left_up_was_doing() -> None:
    """A UAV home from its return but holding (boxed in over a landed one, say) and one gone
    silent: the operator reads which did what, not only that they were not seen down."""
    m = MissionMachine(MissionSettings(uavs_expected=12), started=0.0)
    t = fly_to_track(m, n=12)
    m.operator(t + 1, OperatorWord.RETURN)
    up = fleet(12, landed=True)
    up[3] = replace(up[3], landed=False, armed=True, lifecycle=Lifecycle.HOLDING)
    up[5] = replace(up[5], online=False, landed=False)
    for u in range(6, 12):
        up[u] = replace(up[u], landed=False, armed=True, lifecycle=Lifecycle.IN_FORMATION)
    m.step(t + 1 + m.settings.return_timeout_s + 1, up)
    assert m.phase is Phase.FAILED
    assert m.failure == (
        "UAVs [3, 5, 6, 7, 8, 9, 10, 11] not seen landed and disarmed in time (3: holding, "
        "armed; 5: offline; 6: in_formation, armed; 7: in_formation, armed; 8: in_formation, "
        "armed; 9: in_formation, armed; 10: in_formation, armed; 11: in_formation, armed)")
    m2 = MissionMachine(MissionSettings(uavs_expected=12), started=0.0)
    t = fly_to_track(m2, n=12)
    m2.operator(t + 1, OperatorWord.RETURN)
    up[2] = replace(up[2], landed=False, armed=True, lifecycle=Lifecycle.LANDING)
    m2.step(t + 1 + m2.settings.return_timeout_s + 1, up)
    assert (m2.failure or "").endswith("10: in_formation, armed; 1 more)")  # eight said


def _held_over_landed(error: float | None) -> dict[int, UavView]:
    """UAVs 0 and 1 down, UAV 2 holding over UAV 1 (its land refused by its companion)."""
    down = fleet(3, landed=True, lifecycle=Lifecycle.LANDED, position=(0.0, 0.0, 0.0))
    down[2] = UavView(uav_id=2, online=True, armed=True, landed=False,
                      lifecycle=Lifecycle.HOLDING, position=(0.1, 0.0, 5.0),
                      slot_error_m=error)
    return down


def _operator_landed_with_2_held() -> tuple[MissionMachine, float]:
    """Three UAVs tracked, held and landed by the operator; UAV 2's companion refused the
    land (a UAV below it in its column). The machine and the time tracking began."""
    m = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    t = fly_to_track(m, n=3)
    m.operator(t + 1, OperatorWord.HOLD)
    m.operator(t + 2, OperatorWord.LAND)
    m.held_by_companion(2)
    return m, t


def test_a_uav_held_over_a_landed_one_flies_to_a_clear_column_and_lands() -> None:
    """The operator's land in a hold went straight to the companions; UAV 2's refused
    (a UAV below it in its column). Once the others are down, the mission moves it to a
    clear column (an anchored plan: no target estimate needed) and lands it there."""
    m, t = _operator_landed_with_2_held()
    landing = fleet(3, armed=True, landed=False, lifecycle=Lifecycle.LANDING)
    landing[2] = _held_over_landed(None)[2]
    assert m.step(t + 5, landing) == []  # the others still landing: nothing moves yet
    assert m.step(t + 15, _held_over_landed(None)) == [Relocate((2,))]
    assert m.step(t + 16, _held_over_landed(None)) == []  # asked once
    assert m.relocate_ready(t + 16, moved=True) == [SendCommand(CommandKind.START_FORMATION, 2)]
    assert "UAVs [2] fly to columns 4 m clear" in m.notices[-1].reason
    flying = _held_over_landed(3.0)
    flying[2] = replace(flying[2], lifecycle=Lifecycle.IN_FORMATION)
    assert m.step(t + 18, flying) == []
    flying[2] = replace(flying[2], slot_error_m=0.4)
    assert m.step(t + 22, flying) == [SendCommand(CommandKind.LAND, 2)]
    assert "in clear columns after 6.0 s: landing" in m.notices[-1].reason
    assert m.held_over == ()
    m.step(t + 30, fleet(3, landed=True))
    assert m.phase is Phase.DONE


def test_a_uav_that_refused_to_return_flies_to_a_clear_column_and_returns() -> None:
    """The operator's return went straight to the companions; UAV 2's refused (a UAV in
    its column: the return's climb would meet it). Once the others are home and down, the
    mission moves it to a clear column and sends it the return from there; held for good,
    it is named in the failure."""
    m = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    t = fly_to_track(m, n=3)
    assert m.operator(t + 1, OperatorWord.RETURN) == [SendCommand(CommandKind.RETURN)]
    m.held_by_companion(2)
    assert m.step(t + 15, _held_over_landed(None)) == [Relocate((2,))]
    assert m.relocate_ready(t + 15, moved=True) == [SendCommand(CommandKind.START_FORMATION, 2)]
    assert m.notices[-1].reason.endswith("then return")
    flying = _held_over_landed(0.3)
    flying[2] = replace(flying[2], lifecycle=Lifecycle.IN_FORMATION)
    assert m.step(t + 20, flying) == [SendCommand(CommandKind.RETURN, 2)]
    assert "in clear columns after 5.0 s: returning" in m.notices[-1].reason
    m.step(t + 30, fleet(3, landed=True))
    assert m.phase is Phase.DONE

    stuck = MissionMachine(MissionSettings(uavs_expected=3), started=0.0)
    t = fly_to_track(stuck, n=3)
    stuck.operator(t + 1, OperatorWord.RETURN)
    stuck.held_by_companion(2)
    stuck.step(t + 15, _held_over_landed(None))
    stuck.relocate_ready(t + 15, moved=False, why="no column 4 m clear")
    stuck.step(t + 1 + stuck.settings.land_timeout_s + 1, _held_over_landed(None))
    assert stuck.phase is Phase.RETURN  # an RTL takes longer than a land
    stuck.step(t + 1 + stuck.settings.return_timeout_s + 1, _held_over_landed(None))
    assert stuck.failure == "UAVs [2] held under a UAV above them, not returned"


def test_a_held_uav_whose_column_cleared_lands_from_where_it_holds() -> None:
    """The UAV it held for has gone (a return: home): its own column is the clear one, so
    it is told to land (return) there, not to fly a plan it is already at (the companion
    would have failed the start for the land that superseded it)."""
    m, t = _operator_landed_with_2_held()
    assert m.step(t + 15, _held_over_landed(None)) == [Relocate((2,))]
    assert m.relocate_ready(t + 15, moved=True, in_place=(2,)) == [
        SendCommand(CommandKind.LAND, 2)]
    assert m.notices[-1].reason == "UAVs [2] are in clear columns where they hold: land"
    assert m.step(t + 16, _held_over_landed(None)) == []  # nothing to fly
    m.step(t + 20, fleet(3, landed=True))
    assert m.phase is Phase.DONE


def test_a_held_uav_that_cannot_be_moved_stays_held_and_is_named() -> None:
    m, t = _operator_landed_with_2_held()
    assert m.step(t + 15, _held_over_landed(None)) == [Relocate((2,))]
    assert m.relocate_ready(t + 15, moved=False, why="no column 4 m clear") == []
    assert "UAVs [2] stay held: no column 4 m clear; land them by hand" in m.notices[-1].reason
    m.step(t + 2 + m.settings.land_timeout_s + 1, _held_over_landed(None))
    assert m.failure == "UAVs [2] held over a UAV below them, not landed"


def test_a_relocation_not_reached_in_time_lands_anyway() -> None:
    m, t = _operator_landed_with_2_held()
    m.step(t + 15, _held_over_landed(None))
    m.relocate_ready(t + 15, moved=True)
    holding = _held_over_landed(3.0)
    limit = m.settings.landing.timeout_s
    assert m.step(t + 15 + 2.5, holding) == [SendCommand(CommandKind.START_FORMATION, 2)]
    assert m.step(t + 15 + limit, holding) == [SendCommand(CommandKind.LAND, 2)]
    assert "landing anyway" in m.notices[-1].reason


def test_the_operators_land_spreads_a_formation_but_not_a_hold() -> None:
    m = MissionMachine(MissionSettings(uavs_expected=2), started=0.0)
    t = fly_to_track(m, n=2)
    assert m.operator(t + 1, OperatorWord.LAND) == [SpreadToLand()]
    m2 = MissionMachine(MissionSettings(uavs_expected=2), started=0.0)
    t = fly_to_track(m2, n=2)
    m2.operator(t + 1, OperatorWord.HOLD)
    assert m2.operator(t + 2, OperatorWord.LAND) == [SendCommand(CommandKind.LAND)]
    assert m2.spread_ready(t + 2, spreading=True) == []  # nobody asked: no spread
    m2.step(t + 20, fleet(2, landed=True))
    assert m2.phase is Phase.DONE


def test_a_hold_in_the_landing_formation_resumes_the_landing_not_the_tracking() -> None:
    s = MissionSettings(uavs_expected=2, track_duration_s=10.0)
    m, t = _spreading(s)
    assert m.operator(t + 11, OperatorWord.HOLD) == [SendCommand(CommandKind.HOLD)]
    assert m.step(t + 12, _in_columns(2, 0.2)) == []  # holding: no land command
    go = m.operator(t + 20, OperatorWord.RESUME)
    assert go == [SendCommand(CommandKind.START_FORMATION, u) for u in (0, 1)]
    assert m.phase is Phase.LAND
    assert m.step(t + 25, _in_columns(2, 0.5)) == [SendCommand(CommandKind.LAND)]
