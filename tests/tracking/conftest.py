"""Formations shared by the tracking tests."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from infoswarm.domain.plan import Sensor

Array = npt.NDArray[np.float64]


def ring(n: int, radius: float = 6.0, height: float = 2.0) -> Array:
    """``n`` offsets evenly spread on a horizontal circle about the target."""
    az = 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(az), radius * np.sin(az), np.full(n, height)], axis=1)


SIX = ring(6)
SIX_KINDS = [Sensor.CAMERA] * 5 + [Sensor.LIDAR]
