"""A loop that runs late widens its separation zone's reaction time by its own gaps
beyond the allowance (companion.control.late): the zone then starts farther out, so a
pair closing while neither UAV can answer is pushed apart sooner; a loop whose gaps stay
within the allowance flies the settings as they are."""

from __future__ import annotations

import math

import pytest

from companion.control import (
    ControlParams,
    NeighbourKinematics,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
)
from companion.control.late import STEP_S, LateReaction
from companion.settings import COMPANION_CONTROL

PERIOD = 1.0 / COMPANION_CONTROL.rate_hz


def params(**update: object) -> ControlParams:
    return ControlParams.from_settings(COMPANION_CONTROL.model_copy(update=update))


def ticks(late: LateReaction, gaps: list[float], start: float = 100.0) -> list[ControlParams]:
    """The parameters of each tick of a loop whose setpoints are ``gaps`` apart."""
    out, previous, now = [late.at(start, None)], start, start
    for gap in gaps:
        now = previous + gap
        out.append(late.at(now, previous))
        previous = now
    return out


def test_a_loop_on_time_flies_the_settings_own_parameters() -> None:
    base = params()
    late = LateReaction(base)
    jittered = [PERIOD, 1.2 * PERIOD, 0.8 * PERIOD, 1.45 * PERIOD, PERIOD] * 20
    # late by the demo's measure (over 1.5 periods), within what t_react allows for
    slow = [3 * PERIOD, PERIOD, base.late_allowance, PERIOD]
    assert all(p is base for p in ticks(late, jittered + slow))
    assert late.widening_s == 0.0


def test_the_widening_is_the_gap_beyond_the_allowance() -> None:
    base = params(separation_late_allowance_s=0.1)
    assert ticks(LateReaction(base), [0.15])[-1].reaction_s == pytest.approx(
        base.reaction_s + 0.05)
    # the allowance is at least a period: an on-time loop never widens
    tiny = params(separation_late_allowance_s=0.0)
    assert all(p is tiny for p in ticks(LateReaction(tiny), [PERIOD] * 10))
    assert ticks(LateReaction(tiny), [0.05])[-1].reaction_s == pytest.approx(
        tiny.reaction_s + 0.05 - PERIOD)


def test_a_late_gap_widens_the_reaction_time_for_a_window_then_it_ages_out() -> None:
    base = params()
    late = LateReaction(base)
    window = base.late_window
    gaps = [PERIOD] * 10 + [0.36] + [PERIOD] * int(0.9 * window / PERIOD)
    seen = ticks(late, gaps)
    widened = base.reaction_s + math.ceil((0.36 - base.late_allowance) / STEP_S - 1e-9) * STEP_S
    assert all(p is base for p in seen[:11])
    assert [p.reaction_s for p in seen[11:]] == pytest.approx([widened] * (len(seen) - 11))
    assert len({id(p) for p in seen[11:]}) == 1  # one parameter set per widening, made once
    assert late.widening_s == pytest.approx(0.36 - base.late_allowance)
    # the rest of the parameters are the settings' own
    assert seen[-1].zone_base == base.zone_base and seen[-1].k1 == base.k1
    late_at = 100.0 + sum(gaps[:11])
    later = late_at + window + 0.1  # a window after the late gap, on time since
    assert late.at(later, later - PERIOD) is base


def test_the_longest_gap_of_the_window_holds_over_shorter_late_ones() -> None:
    late = LateReaction(params())
    seen = ticks(late, [0.5, 0.1, 0.1, 0.1])
    widened = params().reaction_s + 0.5 - params().late_allowance
    assert [p.reaction_s for p in seen[1:]] == pytest.approx([widened] * 4)


def test_the_widening_is_capped_and_can_be_turned_off() -> None:
    capped = LateReaction(params(separation_late_cap_s=0.25))
    assert ticks(capped, [3.0])[-1].reaction_s == pytest.approx(params().reaction_s + 0.25)
    off = params(separation_late_window_s=0.0)
    assert ticks(LateReaction(off), [3.0])[-1] is off
    unseparated = params(separation=False)
    assert ticks(LateReaction(unseparated), [3.0])[-1] is unseparated


def test_the_first_setpoint_of_a_stream_has_no_gap_to_judge() -> None:
    base = params()
    assert LateReaction(base).at(5.0, None) is base


def test_the_widened_zone_pushes_a_closing_pair_apart_where_the_on_time_one_does_not() -> None:
    """Another UAV closing at 2 m/s, at a distance between the edges of the on-time zone
    and the late loop's (wider by 0.26 s at 2 m/s): only the late loop's law pushes away.
    The formation's part of the two steps is the same."""
    base = params()
    late = ticks(LateReaction(base), [0.36])[-1]
    target = TargetPrediction((0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    closing = 2.0  # m/s: the other flies toward us

    def zone(p: ControlParams) -> float:
        return p.zone_base + closing * p.reaction_s + closing**2 / (2.0 * p.a_brake)

    r = 0.5 * (zone(base) + zone(late))  # between the two zones' edges
    assert zone(base) < r < zone(late)
    # each at its slot, so the formation's part is the other's velocity alone
    geometry = SlotGeometry(slot=0, is_leader=True, offsets=((0.0, 0.0, 0.0), (r, 0.0, 0.0)),
                            neighbours=frozenset({1}))
    own = UavKinematics((0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    other = NeighbourKinematics(1, (r, 0.0, 10.0), (-closing, 0.0, 0.0))
    on_time = control_step(own, [other], geometry, target, PERIOD, base)
    running_late = control_step(own, [other], geometry, target, PERIOD, late)
    assert on_time.accel == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert running_late.accel[0] < -0.1  # pushed away (toward -x)
