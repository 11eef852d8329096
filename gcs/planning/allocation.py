"""UAV-sensor allocation: the greedy Alg. 1 and the objective every baseline shares.

Objective (paper eq. P1): ``J(U) = log det F(U) - sum_{v in U} cost_v`` with
``F(U) = F0 + sum_{v in U} F_v`` and ``cost_v = w1 E_comm + w2 C_sensor``.

One greedy step is one batched array operation over all of V: by the matrix determinant
lemma the gain of candidate v is ``log det(I + A_v F^-1 A_v^T)`` with ``A_v = Q^-1/2 O_v``
(padded to 3x3, so cameras and LiDARs go through the same closed-form 3x3 determinant).
With ``F^-1 = L L^T`` (Cholesky), ``C_v = A_v L`` and the gain is ``log det(I + C_v C_v^T)``.

Constraints beyond the paper (spec): two chosen UAVs are at least ``d_sep`` apart, a grid
point holds at most one UAV, and at most ``fleet_max`` UAVs of each sensor are chosen.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.grid import CandidateSet
from gcs.planning.sensors import CAMERA, LIDAR, Array, logdet


@dataclass(frozen=True)
class Limits:
    """What a chosen set must respect."""

    n_max: int
    d_sep_m: float
    camera_max: int | None = None
    lidar_max: int | None = None

    def cap(self, sensor: int) -> int | None:
        return self.camera_max if sensor == CAMERA else self.lidar_max


@dataclass(frozen=True)
class Allocation:
    """A chosen set of candidates, in pick order, with its figures."""

    chosen: tuple[int, ...]
    logdet_f: float
    objective_j: float
    gains: tuple[float, ...] = ()
    """the greedy gain G of each pick (empty for baselines)"""


def swarm_fim(c: CandidateSet, chosen: Sequence[int], f0: Array) -> Array:
    """F(U) = F0 + sum of the chosen candidates' FIMs."""
    idx = np.asarray(chosen, dtype=np.int64)
    out: Array = f0 + c.f[idx].sum(axis=0)
    return out


def evaluate(c: CandidateSet, chosen: Sequence[int], f0: Array) -> Allocation:
    """log det F and J of a chosen set."""
    ld = float(logdet(swarm_fim(c, chosen, f0)))
    cost = float(c.cost[np.asarray(chosen, dtype=np.int64)].sum())
    return Allocation(tuple(int(i) for i in chosen), ld, ld - cost)


def _det3_sym(m00: Array, m11: Array, m22: Array, m01: Array, m02: Array,
              m12: Array) -> Array:
    return (m00 * (m11 * m22 - m12 * m12) - m01 * (m01 * m22 - m12 * m02)
            + m02 * (m01 * m12 - m11 * m02))


def information_gains(a: Array, f: Array) -> Array:
    """``log det(F + A_v^T A_v) - log det F`` for every candidate v, shape (n,)."""
    lower = np.linalg.cholesky(np.linalg.inv(f))
    cm = a @ lower  # (n, 3, 3)
    c0, c1, c2 = cm[:, 0, :], cm[:, 1, :], cm[:, 2, :]
    det = _det3_sym(1.0 + np.einsum("ij,ij->i", c0, c0), 1.0 + np.einsum("ij,ij->i", c1, c1),
                    1.0 + np.einsum("ij,ij->i", c2, c2), np.einsum("ij,ij->i", c0, c1),
                    np.einsum("ij,ij->i", c0, c2), np.einsum("ij,ij->i", c1, c2))
    return np.log(det)


def exclude_after_pick(c: CandidateSet, available: npt.NDArray[np.bool_], v: int,
                       d_sep_m: float) -> None:
    """Mark, in place, what picking ``v`` rules out: its grid point and all within d_sep."""
    available &= c.point != c.point[v]
    if d_sep_m > 0:
        gap2 = np.sum((c.r - c.r[v]) ** 2, axis=1)
        available &= gap2 >= d_sep_m**2 * (1 - 1e-12)


def greedy(
    c: CandidateSet,
    f0: Array,
    limits: Limits,
    *,
    threshold: float | None,
    with_costs: bool = True,
    size: int | None = None,
) -> Allocation:
    """Alg. 1: add the candidate of largest gain G until ``G <= threshold`` or N_max.

    ``size`` forces exactly that many picks (no threshold, the objective's costs still as
    ``with_costs`` says): the cardinality-constrained greedy the (1 - 1/e) bound is about.
    """
    available = np.ones(c.size, dtype=bool)
    counts = {CAMERA: 0, LIDAR: 0}
    for sensor in (CAMERA, LIDAR):
        if limits.cap(sensor) == 0:
            available &= c.sensor != sensor
    f = f0.copy()
    chosen: list[int] = []
    gains: list[float] = []
    n_goal = size if size is not None else limits.n_max
    while len(chosen) < n_goal and available.any():
        gain = information_gains(c.a, f)
        if with_costs:
            gain = gain - c.cost
        gain = np.where(available, gain, -np.inf)
        v = int(np.argmax(gain))
        if size is None and threshold is not None and gain[v] <= threshold:
            break
        chosen.append(v)
        gains.append(float(gain[v]))
        f = f + c.f[v]
        exclude_after_pick(c, available, v, limits.d_sep_m)
        s = int(c.sensor[v])
        counts[s] += 1
        cap = limits.cap(s)
        if cap is not None and counts[s] >= cap:
            available &= c.sensor != s
    result = evaluate(c, chosen, f0)
    return Allocation(result.chosen, result.logdet_f, result.objective_j, tuple(gains))
