"""The formation's setpoint at one tick, from what the companion holds (pure: times given).

The daemon decides *whether* to fly the formation (in formation, not braking, not keeping
station, its own position fresh); :func:`formation_step` is what it flies then: the target
predicted to the control time (or the anchored plan's fixed point), the planned UAVs'
fresh states (the control sum) and every other UAV's (separation keeping, through the
:class:`~companion.control.OthersScreen`), the silent ones as obstacles over where they can
be (:mod:`companion.control.silent`), and one step of the control law. It returns the
setpoint with what the failsafes need to know: whether a graph neighbour's state is stale
(the neighbour-stale failsafe), and whether a silent UAV was kept clear of.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from companion.control import ControlParams, OthersScreen, SlotGeometry, control_step
from companion.control.silent import silent_obstacles
from companion.inputs import (
    OwnState,
    fixed_target,
    formation_neighbours,
    neighbour_kinematics,
    predict_target,
)
from infoswarm.domain.plan import Plan
from protocol.messages import TargetEstimate, UavState

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class FormationStep:
    velocity: Vec3  # ENU, m/s
    yaw: float  # ENU, rad
    neighbour_stale: bool  # a graph neighbour's state is stale or never heard
    silent: bool  # a UAV heard is silent: kept clear of where it can be


def formation_step(
    uav_id: int,
    own: OwnState,
    plan: Plan,
    geometry: SlotGeometry,
    target: TargetEstimate | None,
    heard: Mapping[int, UavState],
    now: float,
    period: float,
    params: ControlParams,
    stale_s: float,
    coast_s: float,
) -> FormationStep | None:
    """One step of the formation law for UAV ``uav_id`` at ``now`` (UNIX s), or None when
    there is nothing to fly about (no target estimate, and the plan is not anchored).
    ``heard``: the newest state of every other UAV; ``stale_s``: older ones leave the
    control sum; ``coast_s``: how far a silent UAV's last velocity may still carry it (the
    autopilot's own setpoint timeout)."""
    if plan.anchored:  # about a fixed point (the landing formation): no estimate needed
        about = fixed_target(plan)
    elif target is None:
        return None
    else:
        about = predict_target(target, now)
    flown, missing = formation_neighbours(plan, uav_id, heard, now, stale_s)
    graph = geometry.neighbours
    kinematics = own.kinematics()
    screen = OthersScreen(kinematics, geometry, params)
    others = neighbour_kinematics(flown, plan, now, screen)
    silent = False
    if params.separation and len(flown) < len(heard):
        # a UAV heard is silent (flown holds the fresh ones): in the air still, kept clear of
        obstacles = silent_obstacles(heard, flown, uav_id, len(plan.slots), now, stale_s,
                                     coast_s, params.a_brake)
        if obstacles:
            silent = True
            others += [o for o in obstacles if screen.keeps_still(o.position, o.clearance)]
    sp = control_step(kinematics, others, geometry, about, period, params)
    return FormationStep(sp.velocity, sp.yaw, any(slot in graph for slot in missing), silent)
