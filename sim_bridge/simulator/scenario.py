"""The paper's flight-control scenario (spec "Scenario of the paper's evaluation").

A target moving at ``[0.5, 0.3, 0]`` m/s whose heading swings sinusoidally by 15 deg over
60 s; M UAVs at rest on a line at the target's height, centred 20 m from it, 3 m apart;
60 s at 50 Hz. Every number is a field of :class:`ScenarioSettings`.
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from companion.control.settings import ControlSettings

Array = npt.NDArray[np.float64]


class VehicleModel(StrEnum):
    DOUBLE_INTEGRATOR = "double_integrator"  # the paper's: the acceleration is the input
    LAGGED_VELOCITY = "lagged_velocity"  # the mock vehicle's: the velocity setpoint is


class ScenarioSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    duration_s: float = Field(default=60.0, gt=0, le=3600, description="horizon, s (spec)")
    rate_hz: float = Field(default=50.0, ge=1, le=1000, description="step rate, Hz (spec)")
    target_velocity_mps: tuple[float, float, float] = Field(
        default=(0.5, 0.3, 0.0), description="target's base velocity, ENU m/s (paper Tab. 2)"
    )
    heading_amplitude_deg: float = Field(
        default=15.0, ge=0, le=180, description="heading swing amplitude, deg (spec)"
    )
    heading_period_s: float = Field(
        default=60.0, gt=0, description="period of the heading swing, s (spec)"
    )
    start_distance_m: float = Field(
        default=20.0, ge=0, description="start line centre's distance from the target (spec)"
    )
    start_bearing_deg: float | None = Field(
        default=None,
        description="bearing of the start line centre seen from the target, deg ENU; "
        "None: behind the target (opposite its initial velocity)",
    )
    start_spacing_m: float = Field(default=3.0, gt=0, description="UAV spacing on the line (spec)")
    vehicle: VehicleModel = Field(default=VehicleModel.DOUBLE_INTEGRATOR)
    lag_tau_s: float = Field(
        default=0.3, gt=0, le=10, description="velocity lag time constant (lagged model), s"
    )
    state_noise_m: float = Field(
        default=0.0, ge=0, description="std of the position noise every UAV sees, m"
    )
    seed: int = Field(default=0, ge=0, description="seed of the noise generator")

    @property
    def steps(self) -> int:
        return round(self.duration_s * self.rate_hz)

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


def target_track(s: ScenarioSettings, origin: Array) -> tuple[Array, Array]:
    """Target position and velocity at every step time, shapes ``(steps + 1, 3)``.

    The velocity is the base velocity turned about z by ``A sin(2 pi t / T)``; the position
    its trapezoidal integral from ``origin`` (exact for the straight line).
    """
    t = np.arange(s.steps + 1) * s.dt
    turn = math.radians(s.heading_amplitude_deg) * np.sin(2 * math.pi * t / s.heading_period_s)
    vx, vy, vz = s.target_velocity_mps
    c, sn = np.cos(turn), np.sin(turn)
    vel = np.stack([c * vx - sn * vy, sn * vx + c * vy, np.full_like(t, vz)], axis=1)
    steps = 0.5 * (vel[1:] + vel[:-1]) * s.dt
    pos = origin + np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    return pos, vel


def start_line(s: ScenarioSettings, m: int, target0: Array) -> Array:
    """UAV k at rest on the start line (slot k's UAV), shape ``(m, 3)``."""
    if s.start_bearing_deg is None:
        vx, vy, _ = s.target_velocity_mps
        b = math.atan2(-vy, -vx) if vx * vx + vy * vy > 0 else math.pi
    else:
        b = math.radians(s.start_bearing_deg)
    centre = target0 + s.start_distance_m * np.array([math.cos(b), math.sin(b), 0.0])
    along = np.array([-math.sin(b), math.cos(b), 0.0])
    k = np.arange(m) - (m - 1) / 2
    return np.asarray(centre + k[:, None] * s.start_spacing_m * along, dtype=np.float64)


class SimulateSettings(BaseModel):
    """All one ``infoswarm simulate`` run reads: the ``[control]`` and ``[scenario]`` tables."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    control: ControlSettings = Field(default_factory=ControlSettings)
    scenario: ScenarioSettings = Field(default_factory=ScenarioSettings)
