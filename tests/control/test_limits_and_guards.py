"""Limits hold at every step; bad inputs give a defined setpoint, never an exception."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.control import (
    ControlParams,
    NeighbourKinematics,
    SetpointStatus,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    preset,
)
from infoswarm.domain.plan import Plan
from sim_bridge.simulator import ScenarioSettings, VehicleModel, simulate

PARAMS = ControlParams.from_settings(preset("default"))
TARGET = TargetPrediction((0.0, 0.0, 0.0), (0.5, 0.3, 0.0))
TOL = 1e-9


@pytest.mark.parametrize("law", ["log", "quadratic", "apf"])
@pytest.mark.parametrize("vehicle", list(VehicleModel))
def test_limits_hold_at_every_step(alg2_plan: Plan, law: str, vehicle: VehicleModel) -> None:
    s = preset("default", law=law)
    r = simulate(alg2_plan, s, ScenarioSettings(vehicle=vehicle, duration_s=30.0))
    assert np.linalg.norm(r.v, axis=2).max() <= s.v_max_mps + TOL
    assert np.linalg.norm(r.u_applied, axis=2).max() <= s.a_max_mps2 + TOL
    assert np.linalg.norm(r.u_command, axis=2).max() <= s.a_max_mps2 + TOL
    # the limits are reached: this start needs them
    assert np.linalg.norm(r.u_command, axis=2).max() >= s.a_max_mps2 - 1e-6


def test_lagged_vehicle_reaches_its_slots(alg2_plan: Plan) -> None:
    """The setpoint inverts the vehicle's lag, so a lagging vehicle still gets the
    acceleration the law asks for and the formation converges."""
    from sim_bridge.simulator import flight_metrics

    r = simulate(alg2_plan, preset("default"), ScenarioSettings(vehicle="lagged_velocity"))
    assert flight_metrics(r).final_position_error_m < 0.05


finite = st.floats(-1e3, 1e3, allow_nan=False)
anything = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))
vec = st.tuples(finite, finite, finite)
bad_vec = st.tuples(anything, anything, anything)


@settings(max_examples=300, deadline=None)
@given(
    own_p=bad_vec,
    own_v=bad_vec,
    nbs=st.lists(st.tuples(st.integers(0, 7), bad_vec, bad_vec), max_size=6),
    tgt=st.tuples(bad_vec, bad_vec),
    dt=st.one_of(st.floats(-10, 1e4), st.just(math.nan), st.just(math.inf)),
    law=st.sampled_from(["log", "quadratic", "apf"]),
)
def test_any_input_gives_a_finite_setpoint_within_limits(
    fixture_plan: Plan,
    own_p,
    own_v,
    nbs,
    tgt,
    dt,
    law,  # type: ignore[no-untyped-def]
) -> None:
    params = ControlParams.from_settings(preset("default", law=law))
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    others = [NeighbourKinematics(j, p, v) for j, p, v in nbs]
    sp = control_step(UavKinematics(own_p, own_v), others, geo, TargetPrediction(*tgt), dt, params)
    assert all(math.isfinite(c) for c in (*sp.velocity, *sp.accel, sp.yaw))
    assert math.hypot(*sp.velocity) <= params.v_max + TOL
    assert math.hypot(*sp.accel) <= params.a_max + TOL


def _own(p=(10.0, 0.0, 0.0), v=(1.0, 0.0, 0.0)):  # type: ignore[no-untyped-def]
    return UavKinematics(p, v, yaw=0.7)


def test_nan_own_state_or_target_holds(fixture_plan: Plan) -> None:
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    for own, target in [
        (_own(p=(math.nan, 0.0, 0.0)), TARGET),
        (_own(v=(0.0, math.inf, 0.0)), TARGET),
        (_own(), TargetPrediction((0.0, math.nan, 0.0), (0.0, 0.0, 0.0))),
    ]:
        sp = control_step(own, [], geo, target, 0.02, PARAMS)
        assert sp.status is SetpointStatus.HOLD
        assert sp.velocity == (0.0, 0.0, 0.0)
        assert sp.yaw == 0.7


def test_nan_neighbour_is_dropped_and_counted(fixture_plan: Plan) -> None:
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    good = NeighbourKinematics(0, (5.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    bad = NeighbourKinematics(2, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))
    with_bad = control_step(_own(), [good, bad], geo, TARGET, 0.02, PARAMS)
    without = control_step(_own(), [good], geo, TARGET, 0.02, PARAMS)
    assert with_bad.status is SetpointStatus.DEGRADED and with_bad.dropped == 1
    assert with_bad.velocity == without.velocity


def test_coincident_neighbours_split_along_the_planned_direction(fixture_plan: Plan) -> None:
    """Two UAVs at the same point: both pushes are finite and opposite."""
    p = (3.0, 3.0, 0.0)
    out = []
    for me, other in [(1, 2), (2, 1)]:
        sp = control_step(
            UavKinematics(p, (0.0, 0.0, 0.0)),
            [NeighbourKinematics(other, p, (0.0, 0.0, 0.0))],
            SlotGeometry.from_plan(fixture_plan, me),
            TargetPrediction((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            0.02,
            ControlParams.from_settings(preset("default", separation_sidestep=0.0)),
        )
        out.append(np.array(sp.accel))
    planned = np.subtract(fixture_plan.slots[1].offset, fixture_plan.slots[2].offset)
    assert out[0] @ planned > 0 and out[1] @ planned < 0
    # APF without limits at zero range: finite too
    apf = ControlParams.from_settings(preset("paper", law="apf"))
    sp = control_step(
        UavKinematics(p, (0.0, 0.0, 0.0)),
        [NeighbourKinematics(2, p, (0.0, 0.0, 0.0))],
        SlotGeometry.from_plan(fixture_plan, 1),
        TARGET,
        0.02,
        apf,
    )
    assert all(math.isfinite(c) for c in sp.accel)


def test_dt_zero_keeps_the_velocity_and_minutes_are_cut(fixture_plan: Plan) -> None:
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    zero = control_step(_own(), [], geo, TARGET, 0.0, PARAMS)
    assert zero.velocity == (1.0, 0.0, 0.0) and zero.status is SetpointStatus.DEGRADED
    long = control_step(_own(), [], geo, TARGET, 120.0, PARAMS)
    cut = control_step(_own(), [], geo, TARGET, PARAMS.dt_max, PARAMS)
    assert long.velocity == cut.velocity and long.status is SetpointStatus.DEGRADED
    normal = control_step(_own(), [], geo, TARGET, 0.02, PARAMS)
    assert normal.status is SetpointStatus.NOMINAL


def test_orphan_follower_flies_to_its_own_slot(fixture_plan: Plan) -> None:
    """No fresh neighbour: the follower tracks its slot about the target estimate."""
    geo = SlotGeometry.from_plan(fixture_plan, 2)
    x, y, z = np.add(TARGET.position, fixture_plan.slots[2].offset)
    own = UavKinematics((float(x) + 4.0, float(y), float(z)), (0.5, 0.3, 0.0))
    sp = control_step(own, [], geo, TARGET, 0.02, PARAMS)
    assert sp.accel[0] < -1.0  # pulled back toward the slot
    # 4 m out is in the assembly's hand-over band: without it, the orphan rule alone acts
    off = ControlParams.from_settings(
        preset("default", orphan_tracks_slot=False, assembly=False)
    )
    assert control_step(own, [], geo, TARGET, 0.02, off).accel == (0.0, 0.0, 0.0)


def test_yaw_faces_the_target(fixture_plan: Plan) -> None:
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    for p, yaw in [((10.0, 0.0, 0.0), math.pi), ((0.0, -5.0, 1.0), math.pi / 2)]:
        sp = control_step(UavKinematics(p, (0.0, 0.0, 0.0)), [], geo, TARGET, 0.02, PARAMS)
        assert math.cos(sp.yaw - yaw) == pytest.approx(1.0)
    above = control_step(_own(p=(0.0, 0.0, 5.0)), [], geo, TARGET, 0.02, PARAMS)
    assert above.yaw == 0.7  # straight above: keep the yaw


def test_own_state_among_the_others_is_ignored(fixture_plan: Plan) -> None:
    geo = SlotGeometry.from_plan(fixture_plan, 1)
    nb = NeighbourKinematics(0, (5.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    me = NeighbourKinematics(1, _own().position, _own().velocity)
    assert control_step(_own(), [nb, me], geo, TARGET, 0.02, PARAMS) == control_step(
        _own(), [nb], geo, TARGET, 0.02, PARAMS
    )


def test_overflow_without_limits_holds_instead_of_sending_infinity(fixture_plan: Plan) -> None:
    params = ControlParams.from_settings(preset("paper", law="quadratic"))
    geo = SlotGeometry.from_plan(fixture_plan, 0)  # the leader: kp term too
    far = UavKinematics((1e308, 0.0, 0.0), (0.0, 0.0, 0.0))  # kp * 1e308 overflows
    sp = control_step(far, [], geo, TARGET, 0.02, params)
    assert sp.status is SetpointStatus.HOLD
    assert sp.velocity == (0.0, 0.0, 0.0)
