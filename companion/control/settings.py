"""Settings of the formation controller, and the ``paper`` preset.

Every default comes from the spec (``shared/spec/model.md``, "Flight control") or the paper
(Tab. "Key Simulation Parameters"); the comment beside each field says which. Choices the
spec leaves open are fields too, explained in ``docs/control.md``.

:class:`ControlSettings` is what an operator writes (pydantic, ranges checked, unknown keys
refused); :class:`companion.control.types.ControlParams` is the same thing as plain floats,
which the control loop reads.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator


class Law(StrEnum):
    """The formation law (paper Sec. IV-C and V-C)."""

    LOG = "log"  # the paper's logarithmic potential, with the spec's length scale l
    QUADRATIC = "quadratic"  # paper eq. quad_control
    APF = "apf"  # paper eq. apf_control


class Damping(StrEnum):
    """What the velocity damping ``-k2 (v_i - v_ref)`` is relative to."""

    ABSOLUTE = "absolute"  # v_ref = 0: the paper's -k2 v_i
    TARGET = "target"  # v_ref = the target's predicted velocity (spec: no steady lag)


class ControlSettings(BaseModel):
    """Gains, limits and safety margins of one UAV's controller. SI units."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    law: Law = Field(default=Law.LOG, description="formation law")
    k1: float = Field(
        default=4.0, gt=0, description="formation gain, s^-2 (paper Tab. Simulation_parameters)"
    )
    k2: float = Field(
        default=1.5,
        gt=0,
        description="velocity damping gain, s^-1 (paper Tab. Simulation_parameters)",
    )
    kp: float = Field(
        default=10.0,
        gt=0,
        description="leader tracking gain, s^-2 (paper Tab. Simulation_parameters)",
    )
    length_scale_m: float = Field(
        default=3.0, gt=0, le=100, description="l of the log potential, m (spec; paper: 1)"
    )
    damping: Damping = Field(default=Damping.TARGET, description="spec: damp relative to target")
    # APF (paper eq. apf_control): the paper gives no values; chosen, see docs/control.md,
    # as are the separation zone's constants and the dt guard below.
    apf_ka: float = Field(default=2.0, gt=0, description="APF attraction gain, s^-2")
    apf_kr: float = Field(default=4.0, ge=0, description="APF repulsion gain, m^3 s^-2")
    apf_d0_m: float = Field(default=2.0, gt=0, description="APF repulsion radius d0, m (= d_sep)")

    limits: bool = Field(default=True, description="apply the speed and acceleration limits")
    v_max_mps: float = Field(default=5.0, gt=0, le=50, description="speed limit, m/s (spec)")
    a_max_mps2: float = Field(default=3.0, gt=0, le=50, description="accel limit, m/s^2 (spec)")

    separation: bool = Field(default=True, description="keep d_sep between UAVs in flight")
    d_sep_m: float = Field(default=2.0, gt=0, le=50, description="minimum separation, m (spec)")
    separation_buffer_m: float = Field(
        default=0.1, ge=0, le=5, description="the zone starts this far outside d_sep, m (chosen)"
    )
    separation_reaction_s: float = Field(
        default=0.3, ge=0, le=5, description="reaction time of the separation zone, s (chosen)"
    )
    separation_gain: float = Field(
        default=6.0, gt=0, description="push per metre of zone depth, s^-2 (chosen)"
    )
    separation_sidestep: float = Field(
        default=1.0,
        ge=0,
        le=5,
        description="sideways part of the push (z x n), per unit of push: pass on the right",
    )
    separation_late_window_s: float = Field(
        default=1.0,
        ge=0,
        le=60,
        description="a loop running late widens the zone's reaction time by its longest gap "
        "(less the allowance) in this window, s; 0: never (chosen, companion.control.late)",
    )
    separation_late_allowance_s: float = Field(
        default=0.1,
        ge=0,
        le=5,
        description="the gap between two setpoints the reaction time already allows for, s: "
        "a longer one widens it by the rest (chosen, companion.control.late)",
    )
    separation_late_cap_s: float = Field(
        default=1.0, ge=0, le=5, description="the most a late loop widens the reaction time, s"
    )
    vehicle_lag_s: float = Field(
        default=0.0,
        ge=0,
        le=5,
        description="time constant of the autopilot's velocity loop, s; 0: double integrator",
    )

    rate_hz: float = Field(default=50.0, ge=1, le=1000, description="control rate, Hz (spec)")
    mass_kg: float = Field(default=1.0, gt=0, description="UAV mass m, kg (spec: 1 unless set)")
    dt_max_s: float = Field(
        default=0.1, gt=0, le=10, description="longest step the law integrates; longer dt is cut"
    )
    orphan_tracks_slot: bool = Field(
        default=True,
        description="a follower with no fresh neighbour flies to its own slot (architecture)",
    )

    # Assembly (issue 11; chosen, see docs/control.md "Assembly"): far from its slot a UAV
    # flies straight to it and hands over to the formation law over a radius band.
    assembly: bool = Field(
        default=True, description="far from its slot, fly straight to it (then hand over)"
    )
    assembly_inner_m: float = Field(
        default=1.0,
        gt=0,
        le=100,
        description="within this of its slot the formation law alone flies the UAV, m",
    )
    assembly_outer_m: float = Field(
        default=4.0,
        gt=0,
        le=500,
        description="beyond this from its slot the straight approach alone flies it, m",
    )
    assembly_speed_mps: float = Field(
        default=5.0,
        gt=0,
        le=50,
        description="approach speed relative to the target, m/s (capped by the speed limit)",
    )
    assembly_approach_gain: float = Field(
        default=1.0,
        gt=0,
        le=20,
        description="approach speed per metre from the slot, s^-1 (slows the approach near it)",
    )
    assembly_velocity_gain: float = Field(
        default=2.0,
        gt=0,
        le=50,
        description="gain of the approach's velocity tracking, s^-1",
    )

    @model_validator(mode="after")
    def _band(self) -> Self:
        if self.assembly_outer_m <= self.assembly_inner_m:
            raise ValueError(
                f"assembly_outer_m ({self.assembly_outer_m}) must exceed assembly_inner_m "
                f"({self.assembly_inner_m}): the hand-over is a band, not a step"
            )
        return self

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    # The paper's law as printed: l = 1 m, damping of the absolute velocity, no limits and
    # no separation keeping (spec "Flight control"), and no assembly phase.
    "paper": {
        "length_scale_m": 1.0,
        "damping": Damping.ABSOLUTE.value,
        "limits": False,
        "separation": False,
        "assembly": False,
    },
}


def preset(name: str, **changes: Any) -> ControlSettings:
    """The named preset (``default`` or ``paper``), with field changes on top."""
    if name not in PRESETS:
        raise KeyError(f"unknown control preset {name!r}; known: {sorted(PRESETS)}")
    return ControlSettings.model_validate({**PRESETS[name], **changes})
