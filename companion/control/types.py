"""What goes into one control update and what comes out. Plain floats, ENU, SI units.

The companion daemon builds these from its MAVLink telemetry, its neighbours' state
messages, the plan and the target estimate; the law reads them and returns a
:class:`Setpoint`. Nothing here does I/O or reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

from companion.control.settings import ControlSettings, Damping, Law
from infoswarm.domain.plan import Plan

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class UavKinematics:
    """The UAV's own state in the mission's ENU frame."""

    position: Vec3  # m
    velocity: Vec3  # m/s
    yaw: float = 0.0  # rad, ENU (from +x, counter-clockwise); kept when the target is overhead


@dataclass(frozen=True, slots=True)
class NeighbourKinematics:
    """Another UAV's fresh state; ``slot`` is its index in the plan. ``clearance`` widens
    its separation zone by that much (m): a silent UAV, known only to be somewhere within
    that distance of ``position`` (:mod:`companion.control.silent`)."""

    slot: int
    position: Vec3  # m
    velocity: Vec3  # m/s
    clearance: float = 0.0  # m


class HeardState(Protocol):
    """Another UAV's state as heard (``protocol.messages.UavState`` is one): position and
    velocity in the mission's ENU frame, and the mission time it was taken."""

    @property
    def position(self) -> Vec3: ...

    @property
    def velocity(self) -> Vec3: ...

    @property
    def stamp(self) -> float: ...


@dataclass(frozen=True, slots=True)
class TargetPrediction:
    """The target estimate predicted to the control time."""

    position: Vec3  # m
    velocity: Vec3  # m/s


@dataclass(frozen=True, slots=True)
class SlotGeometry:
    """The plan as one UAV needs it: its slot, whether it leads, every slot's offset, and
    which slots are its neighbours in the communication graph."""

    slot: int
    is_leader: bool
    offsets: tuple[Vec3, ...]  # every slot's offset from the target, m, indexed by slot
    neighbours: frozenset[int]

    @property
    def offset(self) -> Vec3:
        return self.offsets[self.slot]

    @classmethod
    def from_plan(cls, plan: Plan, slot: int) -> SlotGeometry:
        if not 0 <= slot < plan.size:
            raise ValueError(f"slot {slot} is not in the plan (0..{plan.size - 1})")
        return cls(
            slot=slot,
            is_leader=plan.leader == slot,
            offsets=tuple(s.offset for s in plan.slots),
            neighbours=frozenset(plan.neighbours(slot)),
        )


class SetpointStatus(StrEnum):
    NOMINAL = "nominal"  # every input was usable
    DEGRADED = "degraded"  # some neighbours were dropped (non-finite), or dt was cut
    HOLD = "hold"  # own state or target unusable: brake to zero velocity


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the autopilot gets: the velocity one control period ahead, and the yaw.

    ``velocity`` is finite and within ``v_max``; ``accel`` (the commanded acceleration,
    ``u / m``) within ``a_max`` when the limits are on. ``dropped`` counts neighbours left
    out because their state was not finite.
    """

    velocity: Vec3  # m/s, ENU
    yaw: float  # rad, ENU, faces the target
    accel: Vec3  # m/s^2, ENU
    status: SetpointStatus = SetpointStatus.NOMINAL
    dropped: int = 0


@dataclass(frozen=True, slots=True)
class ControlParams:
    """:class:`ControlSettings` flattened to the floats and flags the loop reads."""

    law: Law
    k1: float
    k2: float
    kp: float
    inv_l2: float  # 1 / l^2
    damp_target: bool
    apf_ka: float
    apf_kr: float
    apf_d0: float
    v_max: float  # math.inf without limits
    a_max: float  # math.inf without limits
    a_brake: float  # braking deceleration assumed by the separation zone (a_max, finite)
    separation: bool
    zone_base: float  # m, where the separation zone starts at zero closing speed: d_sep + buffer
    reaction_s: float
    late_window: float  # s: a late loop's longest gap in it widens reaction_s (0: never)
    late_allowance: float  # s: the gap reaction_s already allows for
    late_cap: float  # s: the most it widens it
    sep_gain: float
    sidestep: float
    inv_mass: float
    period: float
    lag: float  # s, the vehicle's velocity time constant (0: double integrator)
    dt_max: float
    orphan_tracks_slot: bool
    assembly: bool
    asm_inner: float  # m: within it, the formation law alone
    asm_band: float  # m: outer - inner, the hand-over band's width
    asm_speed: float  # m/s, approach speed cap relative to the target
    asm_k_approach: float  # s^-1
    asm_k_velocity: float  # s^-1

    @classmethod
    def from_settings(cls, s: ControlSettings) -> ControlParams:
        return cls(
            law=s.law,
            k1=s.k1,
            k2=s.k2,
            kp=s.kp,
            inv_l2=1.0 / (s.length_scale_m * s.length_scale_m),
            damp_target=s.damping is Damping.TARGET,
            apf_ka=s.apf_ka,
            apf_kr=s.apf_kr,
            apf_d0=s.apf_d0_m,
            v_max=s.v_max_mps if s.limits else math.inf,
            a_max=s.a_max_mps2 if s.limits else math.inf,
            a_brake=s.a_max_mps2,
            separation=s.separation,
            zone_base=s.d_sep_m + s.separation_buffer_m,
            reaction_s=s.separation_reaction_s,
            late_window=s.separation_late_window_s,
            late_allowance=s.separation_late_allowance_s,
            late_cap=s.separation_late_cap_s,
            sep_gain=s.separation_gain,
            sidestep=s.separation_sidestep,
            inv_mass=1.0 / s.mass_kg,
            period=s.period_s,
            lag=s.vehicle_lag_s,
            dt_max=s.dt_max_s,
            orphan_tracks_slot=s.orphan_tracks_slot,
            assembly=s.assembly,
            asm_inner=s.assembly_inner_m,
            asm_band=s.assembly_outer_m - s.assembly_inner_m,
            asm_speed=s.assembly_speed_mps,
            asm_k_approach=s.assembly_approach_gain,
            asm_k_velocity=s.assembly_velocity_gain,
        )
