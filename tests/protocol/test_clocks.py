"""Mission time (protocol.clocks) on a virtual clock: the offset is the smallest difference
of the window, follows a forward step at once and a backward one after the window."""

from __future__ import annotations

import pytest

from protocol.clocks import MissionClock


class Local:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_the_offset_is_the_smallest_difference_and_mission_time_removes_it() -> None:
    local = Local(1000.0)
    clock = MissionClock(local, window_s=10.0)
    assert clock() == 1000.0 and not clock.calibrated  # no router: the local clock
    skew = 2.0
    delays = [0.004, 0.001, 0.010, 0.002, 0.030]
    for k, d in enumerate(delays):
        local.t = 1000.0 + 0.1 * k
        clock.observe(local.t - skew - d)  # the router stamped it d before it arrived
    assert clock.offset_s == pytest.approx(skew + 0.001)
    assert clock() == pytest.approx(local.t - skew - 0.001)


def test_a_forward_step_shows_at_once_a_backward_one_after_the_window() -> None:
    local = Local(0.0)
    clock = MissionClock(local, window_s=10.0)
    for k in range(50):
        local.t = 0.1 * k
        clock.observe(local.t - 1.0)
    assert clock.offset_s == pytest.approx(1.0)
    local.t = 5.0
    clock.observe(local.t - 0.5)  # our clock is now only 0.5 s ahead
    assert clock.offset_s == pytest.approx(0.5)
    for k in range(1, 200):  # now 1.5 s ahead: the old 0.5 s minimum holds for the window
        local.t = 5.0 + 0.1 * k
        clock.observe(local.t - 1.5)
        if local.t < 15.0 - 1e-9:
            assert clock.offset_s == pytest.approx(0.5)
    assert clock.offset_s == pytest.approx(1.5)


def test_a_stamp_off_by_more_than_the_bound_is_refused() -> None:
    local = Local(1e9)
    clock = MissionClock(local, max_offset_s=3600.0)
    clock.observe(0.0)
    assert clock.refused == 1 and not clock.calibrated and clock.offset_s == 0.0
