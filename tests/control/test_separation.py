"""In-flight separation keeping on the default start (the planner's Alg. 2 formation)."""

from __future__ import annotations

from companion.control import preset
from infoswarm.domain.plan import Plan
from sim_bridge.simulator import ScenarioSettings, flight_metrics, simulate

LAWS = ("log", "quadratic", "apf")


def test_no_pair_closer_than_d_sep_with_separation_keeping(alg2_plan: Plan) -> None:
    d_sep = preset("default").d_sep_m
    without = []
    for law in LAWS:
        on = flight_metrics(simulate(alg2_plan, preset("default", law=law)))
        off = flight_metrics(simulate(alg2_plan, preset("default", law=law, separation=False)))
        assert on.min_separation_m >= d_sep, law
        assert on.final_position_error_m <= 0.05, law  # and the slots are still reached
        without.append(off.min_separation_m)
    assert min(without) < d_sep  # without it this start does bring UAVs too close


def test_paper_laws_pass_well_inside_d_sep(alg2_plan: Plan) -> None:
    """Spec: none of the three laws keeps d_sep; on the default start they pass within
    about 0.4-1.2 m of each other."""
    closest = [
        flight_metrics(simulate(alg2_plan, preset("paper", law=law))).min_separation_m
        for law in LAWS
    ]
    assert max(closest) < 1.5
    assert min(closest) > 0.1


def test_separation_costs_less_than_15_percent_energy(alg2_plan: Plan) -> None:
    on = flight_metrics(simulate(alg2_plan, preset("default")))
    off = flight_metrics(simulate(alg2_plan, preset("default", separation=False)))
    assert on.e_total < 1.15 * off.e_total


def test_separation_holds_on_a_crossing_start(fixture_plan: Plan) -> None:
    """A start from which two UAVs of the fixture pass within 0.3 m: still >= d_sep."""
    crossing = ScenarioSettings(start_bearing_deg=30.0)
    off = flight_metrics(simulate(fixture_plan, preset("default", separation=False), crossing))
    on = flight_metrics(simulate(fixture_plan, preset("default"), crossing))
    assert off.min_separation_m < 0.5
    assert on.min_separation_m >= preset("default").d_sep_m


def test_separation_holds_from_every_start_bearing(alg2_plan: Plan) -> None:
    """Start lines all around the target (every 30 deg): the default law keeps d_sep from
    each; where it would have passed closer, keeping d_sep costs in the median < 15 %."""
    d_sep = preset("default").d_sep_m
    costs = []
    for bearing in range(0, 360, 30):
        start = ScenarioSettings(start_bearing_deg=float(bearing))
        on = flight_metrics(simulate(alg2_plan, preset("default"), start))
        off = flight_metrics(simulate(alg2_plan, preset("default", separation=False), start))
        assert on.min_separation_m >= d_sep, bearing
        if off.min_separation_m < d_sep:
            costs.append(on.e_total / off.e_total - 1.0)
    assert len(costs) >= 3  # the sweep does contain close passes
    assert sorted(costs)[len(costs) // 2] < 0.15
