"""companion.setpoint.formation_step: what the daemon flies in formation, and the flags its
failsafes read, against the control law called on the inputs built by hand."""

from __future__ import annotations

from companion.control import ControlParams, control_step
from companion.control.types import NeighbourKinematics, TargetPrediction
from companion.inputs import OwnState, predict_target, slot_geometry
from companion.setpoint import formation_step
from companion.settings import COMPANION_CONTROL
from companion.testing import make_plan
from protocol.messages import TargetEstimate, UavState

PARAMS = ControlParams.from_settings(COMPANION_CONTROL)
NOW, PERIOD, STALE, COAST = 1000.0, 0.02, 0.5, 1.0
OWN = OwnState(position=(1.0, 0.0, 3.0), velocity=(0.5, 0.0, 0.0), yaw=0.0, fix_at=0.0,
               taken_at=0.0)


def state(uav: int, p: tuple[float, float, float], age: float = 0.0) -> UavState:
    return UavState(uav_id=uav, position=p, velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=NOW - age)


def target(p: tuple[float, float, float]) -> TargetEstimate:
    return TargetEstimate(position=p, velocity=(0.2, 0.0, 0.0), position_sigma=(0.1,) * 3,
                          velocity_sigma=(0.1,) * 3, stamp=NOW - 0.1)


def step(plan, estimate, heard):  # type: ignore[no-untyped-def]
    geometry = slot_geometry(plan, 0)
    assert geometry is not None
    return formation_step(0, OWN, plan, geometry, estimate, heard, NOW, PERIOD, PARAMS,
                          STALE, COAST)


def test_no_estimate_nothing_to_fly_unless_the_plan_is_anchored() -> None:
    plan = make_plan([(4.0, 0.0, 3.0), (-4.0, 0.0, 3.0)], [0, 1])
    assert step(plan, None, {1: state(1, (-4.0, 0.0, 3.0))}) is None
    anchored = plan.model_copy(update={"anchored": True, "target": (2.0, 0.0, 0.0)})
    got = step(anchored, None, {1: state(1, (-2.0, 0.0, 3.0))})
    geometry = slot_geometry(anchored, 0)
    assert geometry is not None and got is not None
    # the law about the fixed point at rest, the estimate ignored
    want = control_step(OWN.kinematics(), [NeighbourKinematics(1, (-2.0, 0.0, 3.0),
                                                               (0.0, 0.0, 0.0))],
                        geometry, TargetPrediction((2.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                        PERIOD, PARAMS)
    assert (got.velocity, got.yaw) == (want.velocity, want.yaw)
    assert step(anchored, target((30.0, 0.0, 0.0)), {1: state(1, (-2.0, 0.0, 3.0))}) == got


def test_the_estimate_predicted_to_now_and_the_neighbour_in_the_sum() -> None:
    plan = make_plan([(4.0, 0.0, 3.0), (-4.0, 0.0, 3.0)], [0, 1])
    geometry = slot_geometry(plan, 0)
    assert geometry is not None
    estimate = target((0.0, 0.0, 0.0))
    got = step(plan, estimate, {1: state(1, (-4.0, 0.0, 3.0))})
    assert got is not None
    want = control_step(OWN.kinematics(), [NeighbourKinematics(1, (-4.0, 0.0, 3.0),
                                                               (0.0, 0.0, 0.0))],
                        geometry, predict_target(estimate, NOW), PERIOD, PARAMS)
    assert got.velocity == want.velocity and not got.neighbour_stale and not got.silent


def test_the_failsafes_flags() -> None:
    plan = make_plan([(4.0, 0.0, 3.0), (-4.0, 0.0, 3.0)], [0, 1])
    estimate = target((0.0, 0.0, 0.0))
    stale = step(plan, estimate, {1: state(1, (-4.0, 0.0, 3.0), age=STALE + 0.1)})
    assert stale is not None and stale.neighbour_stale and stale.silent  # and kept clear of
    never = step(plan, estimate, {})
    assert never is not None and never.neighbour_stale and not never.silent
    stranger = step(plan, estimate, {1: state(1, (-4.0, 0.0, 3.0)),
                                     9: state(9, (2.0, 0.0, 3.0), age=5.0)})
    assert stranger is not None and not stranger.neighbour_stale and stranger.silent
