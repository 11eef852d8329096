"""What the world does to the vehicle: wind gusts, GPS error, battery drain. Pure and seeded.

Gusts and GPS error are Gauss-Markov (Ornstein-Uhlenbeck) processes, stepped with their exact
discretisation ``x' = x e^(-dt/tau) + sigma sqrt(1 - e^(-2 dt/tau)) w``, ``w ~ N(0, 1)``, so
their standard deviation is ``sigma`` at any step size. Both start from their stationary
distribution: a vehicle boots with a GPS error already there, as a real one does.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sim_bridge.mock.settings import BatterySettings

Array = npt.NDArray[np.float64]


class GaussMarkov:
    """A vector Ornstein-Uhlenbeck process of per-axis standard deviation ``sigma``."""

    def __init__(self, sigma: Array, tau: float, rng: np.random.Generator) -> None:
        if tau <= 0:
            raise ValueError(f"tau must be > 0, got {tau}")
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.tau = tau
        self._rng = rng
        self.value: Array = self.sigma * rng.standard_normal(self.sigma.shape)
        self._active = bool(np.any(self.sigma))

    def step(self, dt: float) -> Array:
        if not self._active:  # no noise: nothing to draw (and no time to spend)
            return self.value
        decay = math.exp(-dt / self.tau)
        drive = self.sigma * math.sqrt(-math.expm1(-2.0 * dt / self.tau))
        self.value = self.value * decay + drive * self._rng.standard_normal(self.sigma.shape)
        return self.value


class Battery:
    """Charge drawn by a current; voltage falls linearly from 4.2 V to 3.5 V per cell."""

    FULL_CELL_V = 4.2
    EMPTY_CELL_V = 3.5

    def __init__(self, settings: BatterySettings) -> None:
        self.settings = settings
        self.consumed_mah = 0.0
        self.current_a = settings.idle_current_a

    def step(self, dt: float, armed: bool, flying: bool) -> None:
        s = self.settings
        if flying:
            self.current_a = s.hover_current_a
        elif armed:
            self.current_a = s.armed_current_a
        else:
            self.current_a = s.idle_current_a
        self.consumed_mah += self.current_a * dt / 3.6  # A s -> mAh

    @property
    def remaining(self) -> float:
        """Fraction of the capacity left, in [0, 1]."""
        return max(0.0, 1.0 - self.consumed_mah / self.settings.capacity_mah)

    @property
    def voltage(self) -> float:
        per_cell = self.EMPTY_CELL_V + (self.FULL_CELL_V - self.EMPTY_CELL_V) * self.remaining
        return self.settings.cells * per_cell
