"""The controller's inputs, built from telemetry and messages (pure: time is an argument).

Own state from MAVLink (through :mod:`companion.frames`, the one conversion), the target
estimate and the neighbours' states predicted to the control time with their velocities,
and the plan as the slot geometry of this UAV.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from companion.control import NeighbourKinematics, SlotGeometry, TargetPrediction, UavKinematics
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


def predict_target(estimate: TargetEstimate, now: float) -> TargetPrediction:
    """The estimate carried to ``now`` (UNIX s) at constant velocity."""
    dt = max(0.0, now - estimate.stamp)
    return TargetPrediction(
        position=_ahead(estimate.position, estimate.velocity, dt), velocity=estimate.velocity
    )


def neighbour_kinematics(
    fresh: Mapping[int, UavState], plan: Plan, now: float
) -> list[NeighbourKinematics]:
    """The fresh states of other UAVs, predicted to ``now``. One that holds a slot in
    ``plan`` has that slot's index; one that does not (planned out by a re-plan, or of no
    plan) an index past the plan's slots, ``len(plan.slots) + uav_id``: the law keeps clear
    of it (separation) without flying formation with it."""
    out: list[NeighbourKinematics] = []
    for uav_id, state in fresh.items():
        slot = plan.slot_of_uav(uav_id)
        index = slot.index if slot is not None else len(plan.slots) + uav_id
        dt = max(0.0, now - state.stamp)
        out.append(
            NeighbourKinematics(
                slot=index,
                position=_ahead(state.position, state.velocity, dt),
                velocity=state.velocity,
            )
        )
    return out


def slot_geometry(plan: Plan, uav_id: int) -> SlotGeometry | None:
    """This UAV's place in ``plan``; None when the plan gives it no slot."""
    slot = plan.slot_of_uav(uav_id)
    return None if slot is None else SlotGeometry.from_plan(plan, slot.index)


def planned_uavs(plan: Plan, exclude: int) -> dict[int, int]:
    """UAV id -> slot index of every assigned slot but ``exclude``'s."""
    return {s.uav_id: s.index for s in plan.slots if s.uav_id is not None and s.uav_id != exclude}


def station_velocity(position: Vec3, hold: Vec3, gain: float) -> Vec3:
    """Keep station: a velocity back toward ``hold``, proportional to the drift."""
    return (
        -gain * (position[0] - hold[0]),
        -gain * (position[1] - hold[1]),
        -gain * (position[2] - hold[2]),
    )
