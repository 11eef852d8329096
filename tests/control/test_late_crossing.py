"""The late loop's wider zone where it matters: a crossing flown by loops that tick at
their own times (sim_bridge.simulator.crossing, the short subset of
benchmarks/late_separation.py). Eight UAVs cross the middle at once; with every loop at
about 2.8 Hz the zone as set lets pairs closer than d_sep, the widened one keeps them out;
with the loops on time both fly the same crossing."""

from __future__ import annotations

import pytest

from companion.control import ControlSettings
from companion.settings import COMPANION_CONTROL
from sim_bridge.simulator.crossing import GAP_PROFILES, fly_crossing


def control(late: bool) -> ControlSettings:
    return COMPANION_CONTROL.model_copy(
        update={"separation_late_window_s": 1.0 if late else 0.0})


late_360 = GAP_PROFILES["late360"]
on_time = GAP_PROFILES["ontime"]


@pytest.mark.parametrize("seed", [0, 1])
def test_late_loops_keep_d_sep_only_with_the_widened_zone(seed: int) -> None:
    d_sep = COMPANION_CONTROL.d_sep_m
    plain = fly_crossing(8, control(False), late_360, seed)
    widened = fly_crossing(8, control(True), late_360, seed)
    assert plain.closest_m < d_sep and plain.close_pairs > 0  # the crossing is a test
    assert widened.closest_m > d_sep and widened.close_pairs == 0
    assert widened.closest_m > plain.closest_m + 0.5


def test_loops_on_time_fly_the_same_crossing_either_way() -> None:
    plain = fly_crossing(8, control(False), on_time, 0)
    widened = fly_crossing(8, control(True), on_time, 0)
    assert plain == widened
    assert plain.closest_m > COMPANION_CONTROL.d_sep_m + 0.5
    assert plain.off_slot_m < 0.05  # flown through to the antipodal ring


def test_a_crossing_needs_two_uavs() -> None:
    with pytest.raises(ValueError, match="at least 2 UAVs, got 1"):
        fly_crossing(1, control(True), on_time, 0)
