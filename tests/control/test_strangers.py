"""A UAV flying outside the plan (planned out by a re-plan, holding where it was) is kept
clear of: found by the fault matrix (benchmarks/faults.py, row partition-uav), where a UAV
re-planned without a partitioned one flew to 0.16 m of it."""

from __future__ import annotations

import numpy as np

from companion.control import ControlParams, OthersScreen, control_step
from companion.control.types import TargetPrediction, UavKinematics
from companion.inputs import neighbour_kinematics, slot_geometry
from companion.settings import COMPANION_CONTROL
from companion.testing import make_plan
from protocol.messages import UavState


def test_a_uav_outside_the_plan_enters_the_separation_only() -> None:
    plan = make_plan([(0.0, 0.0, 5.0), (6.0, 0.0, 5.0)], [0, 1])
    params = ControlParams.from_settings(COMPANION_CONTROL)
    geometry = slot_geometry(plan, 1)
    assert geometry is not None
    # UAV 1 flies +x to its slot at x = 6; a UAV of no slot hovers in its way at x = 3.5
    own = UavKinematics(position=(2.0, 0.0, 5.0), velocity=(1.0, 0.0, 0.0))
    target = TargetPrediction((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def step_with(x: float | None) -> float:
        fresh = {} if x is None else {7: UavState(
            uav_id=7, position=(x, 0.0, 5.0), velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=100.0)}
        nbs = neighbour_kinematics(fresh, plan, 100.0, OthersScreen(own, geometry, params))
        if x is not None and x < 10.0:
            assert [n.slot for n in nbs] == [2 + 7]  # past the plan's slots
            assert 9 not in geometry.neighbours
        sp = control_step(own, nbs, geometry, target, 0.02, params)
        assert np.isfinite(sp.velocity).all()
        return sp.velocity[0]

    alone, far, near = step_with(None), step_with(60.0), step_with(3.5)
    assert far == alone  # out of every zone: no effect (nor any formation term)
    assert near < alone - 0.1  # it brakes short of the stranger
