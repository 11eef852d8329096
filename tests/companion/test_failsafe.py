"""The failsafe monitors on a virtual clock: each verdict at the time the settings say."""

from __future__ import annotations

import pytest

from companion.failsafe import (
    GroundVerdict,
    GroundWatch,
    LinkVerdict,
    LinkWatch,
    TargetVerdict,
    TargetWatch,
    pilot_took_over,
)
from companion.link.base import FlightMode
from companion.settings import FailsafeSettings, GroundLostAction

S = FailsafeSettings(
    target_fresh_s=0.5, target_extrapolate_s=2.0, ground_keep_station_s=3.0,
    ground_hold_s=10.0, neighbour_stale_s=0.4, link_lost_s=1.5, mode_change_grace_s=1.0,
)


def test_target_fresh_then_extrapolated_then_lost() -> None:
    watch = TargetWatch(S)
    assert watch.verdict(100.0, None) is TargetVerdict.NONE
    assert watch.verdict(100.0, 100.0) is TargetVerdict.FRESH
    assert watch.verdict(100.5, 100.0) is TargetVerdict.FRESH
    assert watch.verdict(100.51, 100.0) is TargetVerdict.EXTRAPOLATING
    assert watch.verdict(102.5, 100.0) is TargetVerdict.EXTRAPOLATING
    assert watch.verdict(102.51, 100.0) is TargetVerdict.LOST


@pytest.mark.parametrize(
    ("action", "final"),
    [(GroundLostAction.LAND, GroundVerdict.LAND), (GroundLostAction.RETURN, GroundVerdict.RETURN)],
)
def test_ground_escalates_and_recovers(action: GroundLostAction, final: GroundVerdict) -> None:
    watch = GroundWatch(S.model_copy(update={"ground_final_action": action}))
    assert watch.update(0.0, alive=True) is GroundVerdict.PRESENT
    assert watch.update(5.0, alive=False) is GroundVerdict.KEEP_STATION
    assert watch.lost_since == 5.0
    assert watch.update(7.99, alive=False) is GroundVerdict.KEEP_STATION
    assert watch.update(8.0, alive=False) is GroundVerdict.HOLD
    assert watch.update(17.99, alive=False) is GroundVerdict.HOLD
    assert watch.update(18.0, alive=False) is final
    assert watch.update(18.1, alive=True) is GroundVerdict.PRESENT
    assert watch.lost_since is None
    # a new loss starts a new count
    assert watch.update(30.0, alive=False) is GroundVerdict.KEEP_STATION


def test_link_never_up_lost() -> None:
    watch = LinkWatch(S)
    assert watch.verdict(10.0, None) is LinkVerdict.NEVER
    assert watch.verdict(10.0, 8.5) is LinkVerdict.UP
    assert watch.verdict(10.01, 8.5) is LinkVerdict.LOST


def test_pilot_takeover_after_grace_only() -> None:
    expected = {FlightMode.OFFBOARD}
    assert not pilot_took_over(10.0, FlightMode.OFFBOARD, expected, 5.0, 1.0)
    # our own request 0.5 s ago: the heartbeat may still show the old mode
    assert not pilot_took_over(10.0, FlightMode.HOLD, expected, 9.5, 1.0)
    assert pilot_took_over(10.0, FlightMode.HOLD, expected, 9.0, 1.0)
    assert pilot_took_over(10.0, FlightMode.MANUAL, expected, None, 1.0)
    # nothing claimed, nothing to detect
    assert not pilot_took_over(10.0, FlightMode.MANUAL, set(), None, 1.0)
