"""Formation baselines (spec "FOV-oriented formation", Baselines).

- Uniform enclosure: the same sensors, in Alg. 1's pick order, evenly spaced in azimuth
  from 0 deg, all at the mean range and mean |elevation| of the Alg. 1 formation (above the
  target, so it serves air and ground alike).
- Hemispherical random formations: grid points of V with el >= 0 drawn at random, with the
  same sensor budget, each sensor on a point it can use, distinct points, d_sep kept.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.planning.allocation import exclude_after_pick
from gcs.planning.grid import CandidateSet, spherical_to_enu
from gcs.planning.sensors import Array


def uniform_enclosure(r: Array) -> Array:
    """Offsets of the uniform enclosure of a formation ``r`` (same count, same order)."""
    m = r.shape[0]
    d = np.linalg.norm(r, axis=1)
    el = np.abs(np.arcsin(np.clip(r[:, 2] / d, -1.0, 1.0)))
    az = 2 * np.pi * np.arange(m) / m
    return spherical_to_enu(np.full(m, d.mean()), az, np.full(m, el.mean()))


def hemispherical_draws(
    upper: CandidateSet, sensors: npt.NDArray[np.int8], d_sep_m: float, draws: int,
    rng: np.random.Generator,
) -> list[Array]:
    """Random formations from ``upper`` (candidates with el >= 0) with the given sensors.

    A draw that runs out of room (d_sep leaves no point) is redrawn, up to 20 times per
    formation asked for; fewer formations come back only if that budget is spent.
    """
    out: list[Array] = []
    for _ in range(20 * draws):
        if len(out) == draws:
            break
        available = np.ones(upper.size, dtype=bool)
        picks: list[int] = []
        for want in sensors:
            pool = np.flatnonzero(available & (upper.sensor == want))
            if pool.size == 0:
                break
            v = int(rng.choice(pool))
            picks.append(v)
            exclude_after_pick(upper, available, v, d_sep_m)
        if len(picks) == len(sensors):
            out.append(upper.r[np.array(picks)])
    return out
