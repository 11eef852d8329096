"""UAV-sensor allocation: the greedy Alg. 1 and the objective every baseline shares.

Objective (paper eq. P1): ``J(U) = log det F(U) - sum_{v in U} cost_v`` with
``F(U) = F0 + sum_{v in U} F_v`` and ``cost_v = w1 E_comm + w2 C_sensor``.

One greedy step is one batched array operation over all of V: by the matrix determinant
lemma the gain of candidate v is ``log det(I + A_v F^-1 A_v^T) = log det(I + L^T F_v L)``
with ``A_v = Q^-1/2 O_v``, ``F_v = A_v^T A_v`` and ``F^-1 = L L^T`` (Cholesky): one matrix
product gives the symmetric 3x3 ``L^T F_v L`` of every candidate (cameras and LiDARs
alike), then a closed-form determinant.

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


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def information_gains(f_cand: Array, f: Array) -> Array:
    """``log det(F + F_v) - log det F`` for every candidate FIM ``F_v`` in ``(n, 3, 3)``.

    Matrix determinant lemma: with ``F^-1 = L L^T`` the gain is ``log det(I + L^T F_v L)``;
    the six entries of ``L^T F_v L`` for all candidates are one matrix product of
    ``(6, 9)`` (the Kronecker products of L's columns) with the flattened ``F_v`` ``(9, n)``.
    """
    lower = np.linalg.cholesky(np.linalg.inv(f))
    weights = np.stack([np.outer(lower[:, a], lower[:, b]).ravel() for a, b in _PAIRS], 1)
    s = weights.T @ f_cand.reshape(-1, 9).T  # (6, n): each row contiguous
    det = _det3_sym(1.0 + s[0], 1.0 + s[1], 1.0 + s[2], s[3], s[4], s[5])
    out: Array = np.log(det)
    return out


TIE = 1e-9  # relative: gains this close are ties (the flips make exact ties in theory)


def _first_of_best(score: Array) -> int:
    """The first (lowest-index) candidate whose score ties the best within ``TIE``.

    Exact ties are common (a candidate and its antipode carry the same information), and
    rounding must not decide them: the lowest index, i.e. grid order, does.
    """
    best = float(score.max())
    return int(np.flatnonzero(score >= best - TIE * max(1.0, abs(best)))[0])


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
        gain = information_gains(c.f, f)
        if with_costs:
            gain = gain - c.cost
        gain = np.where(available, gain, -np.inf)
        v = _first_of_best(gain)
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


def _free_of(c: CandidateSet, others: Sequence[int], limits: Limits) -> npt.NDArray[np.bool_]:
    """Candidates that can join ``others`` (separation, one per point, fleet caps)."""
    free = np.ones(c.size, dtype=bool)
    for v in others:
        exclude_after_pick(c, free, v, limits.d_sep_m)
    for sensor in (CAMERA, LIDAR):
        cap = limits.cap(sensor)
        if cap is not None and sum(int(c.sensor[v]) == sensor for v in others) >= cap:
            free &= c.sensor != sensor
    return free


def local_search(c: CandidateSet, f0: Array, limits: Limits, start: Allocation,
                 max_moves: int = 100) -> Allocation:
    """Beyond the paper: improve J from ``start`` by add, remove and swap moves.

    J is not monotone (the costs), and Alg. 1 cannot take back a pick: with the defaults
    its first pick, the one LiDAR, is worth less than its cost once cameras are in. Each
    round evaluates every move in batch (the swaps of chosen i for every v are one
    :func:`information_gains` call about ``F - F_i``) and takes the best; it stops when
    none raises J.
    """
    chosen = list(start.chosen)
    current = evaluate(c, chosen, f0).objective_j
    for _ in range(max_moves):
        f = swarm_fim(c, chosen, f0)
        best_j, best_set = current, None
        if len(chosen) < limits.n_max:  # add
            j_add = float(logdet(f)) + information_gains(c.f, f) - c.cost - c.cost[chosen].sum()
            j_add = np.where(_free_of(c, chosen, limits), j_add, -np.inf)
            v = int(np.argmax(j_add))
            if j_add[v] > best_j:
                best_j, best_set = float(j_add[v]), [*chosen, v]
        for i, u in enumerate(chosen):
            rest = chosen[:i] + chosen[i + 1:]
            base_cost = c.cost[rest].sum() if rest else 0.0
            if rest:  # remove
                j_rm = float(logdet(f - c.f[u])) - base_cost
                if j_rm > best_j:
                    best_j, best_set = j_rm, rest
            f_rest = f - c.f[u]  # swap u -> v
            j_sw = float(logdet(f_rest)) + information_gains(c.f, f_rest) - c.cost - base_cost
            j_sw = np.where(_free_of(c, rest, limits), j_sw, -np.inf)
            v = int(np.argmax(j_sw))
            if j_sw[v] > best_j:
                best_j, best_set = float(j_sw[v]), [*rest, v]
        if best_set is None or best_j <= current + 1e-12:
            break
        chosen, current = best_set, best_j
    return evaluate(c, chosen, f0)
