"""Target trackers behind one interface (pure, clock passed in).

The ground service asks a tracker for the target's predicted state at a time ``t``; the
plan's prior information ``F0`` is the inverse of that prediction's position covariance
(spec "Sensors and their information"). Two implementations:

- :class:`ConstantVelocityKF`: a constant-velocity Kalman filter fed with noisy position
  observations (in simulation, of the target truth that ``sim_bridge`` publishes). White
  acceleration noise of spectral density ``q`` (m^2 s^-3) per axis; the discrete process
  noise is the exact one for that model.
- :class:`ExternalTrack`: the output of somebody else's tracker (position, velocity,
  covariance at a stamp), extrapolated with the same constant-velocity model.

State order: ``[x, y, z, vx, vy, vz]`` in the mission's ENU frame, metres and seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from infoswarm.domain.estimate import TrackEstimate

Array = npt.NDArray[np.float64]


class TargetTracker(Protocol):
    def estimate(self, t: float) -> TrackEstimate | None:
        """The prediction at time ``t``; ``None`` before the first observation."""
        ...


class TrackerSettings(BaseModel):
    """Constant-velocity Kalman filter settings."""

    model_config = ConfigDict(extra="forbid")

    accel_psd: float = Field(
        default=0.01, gt=0.0, description="white-acceleration spectral density q, m^2/s^3; "
        "the paper's target (0.58 m/s, heading swinging 15 deg over 60 s) accelerates at "
        "at most 0.016 m/s^2, which 0.01 follows without lag"
    )
    initial_velocity_sigma: float = Field(
        default=2.0, gt=0.0, description="m/s, before the first velocity is observed"
    )
    max_gap_s: float = Field(
        default=10.0, gt=0.0, description="an observation this long after the last one "
        "starts a new track (the old velocity says nothing any more)"
    )


def cv_transition(dt: float) -> Array:
    f = np.eye(6)
    f[:3, 3:] = dt * np.eye(3)
    return f


def cv_process_noise(dt: float, q: float) -> Array:
    """Exact discrete process noise of the continuous white-acceleration model."""
    i3 = np.eye(3)
    block: Array = np.block([[dt**3 / 3 * i3, dt**2 / 2 * i3], [dt**2 / 2 * i3, dt * i3]])
    return q * block


def _finite(x: Array) -> bool:
    return bool(np.all(np.isfinite(x)))


@dataclass
class ConstantVelocityKF:
    """Constant-velocity Kalman filter of position observations."""

    settings: TrackerSettings = field(default_factory=TrackerSettings)
    _x: Array | None = None
    _p: Array | None = None
    _stamp: float = -math.inf
    rejected: int = 0  # observations refused (non-finite, out of order)

    def update(self, t: float, position: Array, sigma_m: float) -> bool:
        """Fuse an observation of the target's position at ``t``; False if refused."""
        z = np.asarray(position, dtype=np.float64).reshape(3)
        if not (_finite(z) and math.isfinite(t) and sigma_m > 0 and math.isfinite(sigma_m)):
            self.rejected += 1
            return False
        r = sigma_m**2 * np.eye(3)
        if self._x is not None and t < self._stamp - 1e-9:
            self.rejected += 1  # out of order: the filter does not run backwards
            return False
        if self._x is None or self._p is None or t - self._stamp > self.settings.max_gap_s:
            self._x = np.concatenate([z, np.zeros(3)])
            v0 = self.settings.initial_velocity_sigma**2
            self._p = np.diag([sigma_m**2] * 3 + [v0] * 3)
            self._stamp = t
            return True
        x, p = self._predict(t)
        h = np.hstack([np.eye(3), np.zeros((3, 3))])
        s = h @ p @ h.T + r
        k = np.linalg.solve(s, h @ p).T
        x = x + k @ (z - h @ x)
        i_kh = np.eye(6) - k @ h
        p = i_kh @ p @ i_kh.T + k @ r @ k.T  # Joseph form: stays symmetric and PSD
        self._x, self._p, self._stamp = x, 0.5 * (p + p.T), t
        return True

    def _predict(self, t: float) -> tuple[Array, Array]:
        assert self._x is not None and self._p is not None
        dt = max(0.0, t - self._stamp)
        f = cv_transition(dt)
        return f @ self._x, f @ self._p @ f.T + cv_process_noise(dt, self.settings.accel_psd)

    def estimate(self, t: float) -> TrackEstimate | None:
        if self._x is None:
            return None
        x, p = self._predict(t)
        return TrackEstimate(stamp=t, position=x[:3], velocity=x[3:], covariance=p)


@dataclass
class ExternalTrack:
    """Another tracker's output, extrapolated at constant velocity."""

    accel_psd: float = TrackerSettings.model_fields["accel_psd"].default
    _last: TrackEstimate | None = None

    def set(self, estimate: TrackEstimate) -> None:
        self._last = estimate

    def estimate(self, t: float) -> TrackEstimate | None:
        if self._last is None:
            return None
        dt = max(0.0, t - self._last.stamp)
        f = cv_transition(dt)
        x = f @ np.concatenate([self._last.position, self._last.velocity])
        p = f @ self._last.covariance @ f.T + cv_process_noise(dt, self.accel_psd)
        return TrackEstimate(stamp=t, position=x[:3], velocity=x[3:], covariance=p)
