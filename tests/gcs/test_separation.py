"""gcs.separation.SeparationWatch: a breach of d_sep is told once as it starts, once as it
ends, with the closest distance between; only states fresh enough to say where a UAV is."""

from __future__ import annotations

from gcs.separation import SeparationWatch
from protocol.messages import UavState


def state(uav: int, x: float, stamp: float, vx: float = 0.0) -> UavState:
    return UavState(uav_id=uav, position=(x, 0.0, 10.0), velocity=(vx, 0.0, 0.0), yaw=0.0,
                    stamp=stamp)


def test_a_pair_that_passes_too_close_is_one_breach_with_its_closest_distance() -> None:
    watch = SeparationWatch(d_sep_m=2.0, clear_m=0.5, max_age_s=0.25)
    told = []
    # UAV 2 flies past UAV 1 along x at 1 m/s, 10 Hz ticks; a third UAV far away
    for k in range(101):
        t = 0.1 * k
        told += [(t, b) for b in watch.observe(t, [
            state(1, 0.0, t), state(2, -5.0 + 1.0 * t, t, vx=1.0), state(3, 40.0, t)])]
    assert [b.ended for _, b in told] == [False, True]
    (t_in, start), (t_out, end) = told
    assert start.pair == (1, 2) and 3.0 < t_in <= 3.1 + 1e-9  # 1.9 m at t = 3.1 s
    assert start.distance_m < 2.0
    assert start.text == f"UAVs 1 and 2 are {start.distance_m:.2f} m apart (d_sep 2 m)"
    assert end.closest_m < 0.05  # they passed through each other at t = 5 s
    assert end.distance_m >= 2.5 and 7.4 < t_out <= 7.6 + 1e-9  # apart by d_sep + clear
    assert "apart again" in end.text and watch.in_breach == frozenset()


def test_states_are_carried_to_the_tick_and_old_ones_are_not_compared() -> None:
    watch = SeparationWatch(d_sep_m=2.0, clear_m=0.5, max_age_s=0.25)
    # 0.2 s old, 3 m apart, closing at 10 m/s: carried to now they are 1 m apart
    got = watch.observe(10.0, [state(1, 0.0, 9.8, vx=5.0), state(2, 3.0, 9.8, vx=-5.0)])
    assert len(got) == 1 and abs(got[0].distance_m - 1.0) < 1e-9
    quiet = SeparationWatch(d_sep_m=2.0, clear_m=0.5, max_age_s=0.25)
    assert quiet.observe(10.0, [state(1, 0.0, 9.5), state(2, 1.0, 10.0)]) == []  # 0.5 s old
    assert quiet.observe(10.0, [state(1, 0.0, 10.0)]) == []


def test_a_breach_stays_open_while_a_state_is_too_old_to_judge() -> None:
    watch = SeparationWatch(d_sep_m=2.0, clear_m=0.5, max_age_s=0.25)
    assert len(watch.observe(0.0, [state(1, 0.0, 0.0), state(2, 1.0, 0.0)])) == 1
    assert watch.observe(1.0, [state(1, 0.0, 1.0), state(2, 9.0, 0.0)]) == []  # 2's old
    assert watch.in_breach == {(1, 2)}
    assert watch.observe(1.1, [state(1, 0.0, 1.1), state(2, 2.2, 1.1)]) == []  # 2.2 < 2.5
    ended = watch.observe(1.2, [state(1, 0.0, 1.2), state(2, 9.0, 1.2)])
    assert [b.ended for b in ended] == [True] and ended[0].closest_m == 1.0


def test_two_aircraft_parked_close_together_are_no_breach() -> None:
    watch = SeparationWatch(d_sep_m=2.0, clear_m=0.5, max_age_s=0.25)
    parked = [state(1, 0.0, 0.0), state(2, 1.5, 0.0)]
    assert watch.observe(0.0, parked, armed=set()) == []
    assert [b.pair for b in watch.observe(0.1, parked, armed={2})] == [(1, 2)]  # one arms
