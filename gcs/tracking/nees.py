"""Consistency of an estimate: the normalised estimation error squared (NEES) and its
chi-square interval."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

Array = npt.NDArray[np.float64]


def position_nees(error: Array, covariance: Array) -> float:
    """``e^T P^-1 e`` of a position error ``e`` (3,) with the estimate's position
    covariance ``P`` (3x3, or the 6x6 state covariance, whose position block is used)."""
    e = np.asarray(error, dtype=np.float64).reshape(3)
    p = np.asarray(covariance, dtype=np.float64)[:3, :3]
    return float(e @ np.linalg.solve(p, e))


def nees_interval(n: float, dim: int = 3, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided ``probability`` interval of the mean of ``n`` independent NEES samples of
    a consistent ``dim``-dimensional estimate: ``n * mean ~ chi2(n * dim)`` (``n`` may be
    an effective, fractional count).

    Samples taken close together in time are correlated (the filter's error decorrelates
    over its time constant), so ``n`` should count independent samples, e.g. the run's
    duration over the sampling interval that decorrelates them; with ``n`` too large the
    interval is too narrow and a consistent filter fails it."""
    if not n >= 1:
        raise ValueError(f"n must be at least 1 (got {n})")
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1) (got {probability})")
    a = (1.0 - probability) / 2.0
    k = n * dim
    return float(chi2.ppf(a, k) / n), float(chi2.ppf(1.0 - a, k) / n)
