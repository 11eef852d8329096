"""The controller's inputs, built from telemetry and messages (pure: time is an argument).

Own state from MAVLink (through :mod:`companion.frames`, the one conversion), the target
estimate and the neighbours' states predicted to the control time with their velocities,
and the plan as the slot geometry of this UAV.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from companion.control import (
    NeighbourKinematics,
    OthersScreen,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
)
from companion.frames import GeodeticOrigin, geodetic_to_enu, ned_to_enu, yaw_ned_to_enu
from companion.link.base import Telemetry
from infoswarm.domain.plan import Plan
from protocol.messages import TargetEstimate, UavState

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class OwnState:
    """This UAV in the mission frame, from its latest GLOBAL_POSITION_INT."""

    position: Vec3  # m, ENU
    velocity: Vec3  # m/s, ENU
    yaw: float  # rad, ENU
    fix_at: float  # monotonic seconds the fix arrived
    taken_at: float  # monotonic seconds the autopilot had it (its own stamp, mapped)

    def kinematics(self) -> UavKinematics:
        return UavKinematics(position=self.position, velocity=self.velocity, yaw=self.yaw)


def own_state(tel: Telemetry, origin: GeodeticOrigin) -> OwnState | None:
    """None until a position has arrived."""
    fix = tel.fix
    if fix is None:
        return None
    yaw_ned = tel.yaw_ned if tel.yaw_ned is not None else fix.heading_ned
    return OwnState(
        position=geodetic_to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m, origin),
        velocity=ned_to_enu(fix.velocity_ned),
        yaw=yaw_ned_to_enu(yaw_ned) if yaw_ned is not None else 0.0,
        fix_at=fix.received_at,
        taken_at=fix.taken_at,
    )


def _ahead(p: Vec3, v: Vec3, dt: float) -> Vec3:
    return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)


def fixed_target(plan: Plan) -> TargetPrediction:
    """An anchored plan's target: its own fixed point, at rest."""
    return TargetPrediction(position=plan.target, velocity=(0.0, 0.0, 0.0))


def predict_target(estimate: TargetEstimate, now: float) -> TargetPrediction:
    """The estimate carried to ``now`` (UNIX s) at constant velocity."""
    dt = max(0.0, now - estimate.stamp)
    return TargetPrediction(
        position=_ahead(estimate.position, estimate.velocity, dt), velocity=estimate.velocity
    )


_SLOT_MAPS: dict[int, tuple[Plan, dict[int, int]]] = {}
_SLOT_MAPS_KEPT = 256  # plans remembered (a fleet host holds one per companion)


def slots_by_uav(plan: Plan) -> Mapping[int, int]:
    """UAV id -> slot index of every assigned slot of ``plan``, built once per plan object
    (the loop asks every tick; a linear search per neighbour would make a tick quadratic in
    the swarm's size)."""
    hit = _SLOT_MAPS.get(id(plan))
    if hit is not None and hit[0] is plan:
        return hit[1]
    if len(_SLOT_MAPS) >= _SLOT_MAPS_KEPT:
        _SLOT_MAPS.clear()
    table = {s.uav_id: s.index for s in plan.slots if s.uav_id is not None}
    _SLOT_MAPS[id(plan)] = (plan, table)
    return table


def neighbour_kinematics(
    fresh: Mapping[int, UavState], plan: Plan, now: float, screen: OthersScreen
) -> list[NeighbourKinematics]:
    """The fresh states of the other UAVs that can change the control step
    (:class:`companion.control.OthersScreen`: the graph neighbours and those near enough
    to matter, not the far side of a large swarm), predicted to ``now``. One that holds a
    slot in ``plan`` has that slot's index; one that does not (planned out by a re-plan,
    or of no plan) an index past the plan's slots, ``len(plan.slots) + uav_id``: the law
    keeps clear of it (separation) without flying formation with it."""
    return screen.select(fresh, slots_by_uav(plan), len(plan.slots), now)


def slot_geometry(plan: Plan, uav_id: int) -> SlotGeometry | None:
    """This UAV's place in ``plan``; None when the plan gives it no slot."""
    slot = plan.slot_of_uav(uav_id)
    return None if slot is None else SlotGeometry.from_plan(plan, slot.index)


def planned_uavs(plan: Plan, exclude: int) -> dict[int, int]:
    """UAV id -> slot index of every assigned slot but ``exclude``'s."""
    return {uav: slot for uav, slot in slots_by_uav(plan).items() if uav != exclude}


_PLANNED: dict[tuple[int, int], tuple[Plan, dict[int, int], tuple[int, ...]]] = {}


def _planned_sorted(plan: Plan, exclude: int) -> tuple[dict[int, int], tuple[int, ...]]:
    """:func:`planned_uavs` and its ids ascending, built once per plan object and UAV."""
    hit = _PLANNED.get((id(plan), exclude))
    if hit is not None and hit[0] is plan:
        return hit[1], hit[2]
    if len(_PLANNED) >= _SLOT_MAPS_KEPT:
        _PLANNED.clear()
    others = planned_uavs(plan, exclude)
    ordered = tuple(sorted(others))
    _PLANNED[(id(plan), exclude)] = (plan, others, ordered)
    return others, ordered


def formation_neighbours(
    plan: Plan, uav_id: int, states: Mapping[int, UavState], now: float, stale_s: float
) -> tuple[dict[int, UavState], tuple[int, ...]]:
    """The states the control law flies on, and the slots of the planned UAVs left out.

    The planned UAVs (every assigned slot but ``uav_id``'s) whose state is at most
    ``stale_s`` old at ``now``, and the fresh UAVs outside the plan (planned out by a
    re-plan, holding: kept clear of), in one pass: the strangers by id, then the planned by
    id (the order of the two passes it replaced, ``tests/companion/
    test_formation_neighbours.py``). Returns ``(states by id, slots missing)``, the slots of
    the planned UAVs whose state is stale or never heard, ascending by UAV id.
    """
    others, ordered = _planned_sorted(plan, uav_id)
    merged: dict[int, UavState] = {}
    for uav in sorted(states):
        if uav not in others:
            state = states[uav]
            if now - state.stamp <= stale_s:
                merged[uav] = state
    missing: list[int] = []
    for uav in ordered:
        heard = states.get(uav)
        if heard is not None and now - heard.stamp <= stale_s:
            merged[uav] = heard
        else:
            missing.append(others[uav])
    return merged, tuple(missing)


def station_velocity(position: Vec3, hold: Vec3, gain: float) -> Vec3:
    """Keep station: a velocity back toward ``hold``, proportional to the drift."""
    return (
        -gain * (position[0] - hold[0]),
        -gain * (position[1] - hold[1]),
        -gain * (position[2] - hold[2]),
    )
