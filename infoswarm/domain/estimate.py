"""The target estimate: the tracker's state of the target at a time, with its covariance.

State order ``[x, y, z, vx, vy, vz]`` in the mission's ENU frame, metres and seconds. The
tracker produces it, the planner takes the inverse of its position covariance as the prior
information ``F0`` (spec "Sensors and their information"), and the ground service
publishes it as ``protocol.messages.TargetEstimate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TrackEstimate:
    """The target's predicted state at ``stamp`` (UNIX s)."""

    stamp: float
    position: Array  # (3,) m, ENU
    velocity: Array  # (3,) m/s, ENU
    covariance: Array  # (6, 6) over [position, velocity]

    @property
    def position_sigma_m(self) -> float:
        """RMS of the position standard deviations, metres."""
        return float(math.sqrt(np.trace(self.covariance[:3, :3]) / 3.0))
