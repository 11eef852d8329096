"""Allocation baselines on Alg. 1's objective and constraints (spec, Baselines).

- :func:`exhaustive`: every feasible allocation (small V only), batched; either the
  maximum of J over all sizes up to N_max, or of f = log det F at one size.
- :func:`monte_carlo`: random feasible allocations (random size, random feasible picks).
- :func:`particle_swarm`: a continuous PSO over N_max slots (position, sensor, on/off per
  slot), each particle decoded to the nearest candidates of V and repaired to feasibility.
- Camera-only and LiDAR-only are Alg. 1 with the other sensor's cap at zero
  (:func:`single_modality`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import numpy.typing as npt

from gcs.planning.allocation import Allocation, Limits, evaluate, greedy
from gcs.planning.grid import CandidateSet
from gcs.planning.sensors import CAMERA, LIDAR, Array, logdet
from infoswarm.errors import PlanningError

MAX_ASSIGNMENTS = 3**13


def conflicts(c: CandidateSet, d_sep_m: float) -> npt.NDArray[np.bool_]:
    """``(n, n)``: candidates that cannot both be chosen (same point or closer than d_sep)."""
    gap2 = np.sum((c.r[:, None, :] - c.r[None, :, :]) ** 2, axis=-1)
    out: npt.NDArray[np.bool_] = (c.point[:, None] == c.point[None, :]) | (
        gap2 < d_sep_m**2 * (1 - 1e-12))
    np.fill_diagonal(out, False)
    return out


def exhaustive(c: CandidateSet, f0: Array, limits: Limits, size: int | None = None) -> Allocation:
    """Exact optimum: of J over sizes 1..N_max, or of f = log det F at exactly ``size``.

    Enumerates every assignment of (nothing, camera, LiDAR) to each grid point of V, 3^P
    of them for P points (a point holds at most one UAV), batched.
    """
    points, slot = np.unique(c.point, return_inverse=True)
    n_pts = points.size
    if 3**n_pts > MAX_ASSIGNMENTS:
        raise PlanningError(f"exhaustive search over 3^{n_pts} assignments is too large "
                            f"(limit {MAX_ASSIGNMENTS}); use a grid of at most 13 points")
    option = np.full((n_pts, 3), -1, dtype=np.int64)  # candidate index per (point, choice)
    option[slot, 1 + c.sensor.astype(np.int64)] = np.arange(c.size)
    digits = (np.arange(3**n_pts)[:, None] // 3 ** np.arange(n_pts)) % 3  # (A, P)
    cand = option[np.arange(n_pts), digits]  # (A, P), -1 where nothing
    used = cand >= 0
    count = used.sum(axis=1)
    ok = (count >= 1) & (count <= limits.n_max)
    if size is not None:
        ok &= count == size
    for sensor in (CAMERA, LIDAR):
        cap = limits.cap(sensor)
        if cap is not None:
            ok &= (used & (c.sensor[cand] == sensor)).sum(axis=1) <= cap
    where = np.zeros((n_pts, 3))
    where[slot] = c.r
    gap2 = np.sum((where[:, None, :] - where[None, :, :]) ** 2, axis=-1)
    for a, b in zip(*np.nonzero(np.triu(gap2 < limits.d_sep_m**2 * (1 - 1e-12), 1)),
                    strict=True):
        ok &= ~(used[:, a] & used[:, b])
    if not ok.any():
        raise PlanningError("no feasible allocation exists")
    cand, used = cand[ok], used[ok]
    f_pad = np.concatenate([c.f, np.zeros((1, 3, 3))])  # index -1: no UAV
    cost_pad = np.concatenate([c.cost, [0.0]])
    ld = logdet(f0 + f_pad[cand].sum(axis=1))
    score = ld if size is not None else ld - cost_pad[cand].sum(axis=1)
    j = int(np.argmax(score))
    return evaluate(c, [int(v) for v in cand[j][used[j]]], f0)


def _random_feasible(c: CandidateSet, clash: npt.NDArray[np.bool_], limits: Limits,
                     k: int, rng: np.random.Generator) -> list[int]:
    picks: list[int] = []
    counts = {CAMERA: 0, LIDAR: 0}
    for v in rng.permutation(c.size):
        s = int(c.sensor[v])
        cap = limits.cap(s)
        if (cap is not None and counts[s] >= cap) or any(clash[v, p] for p in picks):
            continue
        picks.append(int(v))
        counts[s] += 1
        if len(picks) == k:
            break
    return picks


def monte_carlo(c: CandidateSet, f0: Array, limits: Limits, trials: int, samples: int,
                rng: np.random.Generator) -> Allocation:
    """Best J over ``trials * samples`` random feasible allocations of random size."""
    clash = conflicts(c, limits.d_sep_m)
    best: Allocation | None = None
    for _ in range(trials * samples):
        picks = _random_feasible(c, clash, limits, int(rng.integers(1, limits.n_max + 1)), rng)
        if not picks:
            continue
        cand = evaluate(c, picks, f0)
        if best is None or cand.objective_j > best.objective_j:
            best = cand
    if best is None:
        raise PlanningError("no feasible allocation exists")
    return best


def _decode(c: CandidateSet, clash: npt.NDArray[np.bool_], limits: Limits,
            x: Array) -> list[int]:
    """One particle ``(N_max, 5)`` = (x, y, z, sensor, on) per slot -> feasible picks."""
    picks: list[int] = []
    counts = {CAMERA: 0, LIDAR: 0}
    for slot in x:
        if slot[4] < 0.5:
            continue
        want = LIDAR if slot[3] >= 0.5 else CAMERA
        gap = np.where(c.sensor == want, np.sum((c.r - slot[:3]) ** 2, axis=1), np.inf)
        v = int(np.argmin(gap))
        cap = limits.cap(want)
        if (not np.isfinite(gap[v]) or (cap is not None and counts[want] >= cap)
                or any(clash[v, p] or v == p for p in picks)):
            continue
        picks.append(v)
        counts[want] += 1
    return picks


def particle_swarm(c: CandidateSet, f0: Array, limits: Limits, particles: int,
                   iterations: int, rng: np.random.Generator, inertia: float = 0.7,
                   pull: float = 1.5) -> Allocation:
    """Global-best PSO (inertia 0.7, cognitive = social = 1.5) on the decoded J."""
    clash = conflicts(c, limits.d_sep_m)
    lo = np.concatenate([c.r.min(axis=0), [0.0, 0.0]])
    hi = np.concatenate([c.r.max(axis=0), [1.0, 1.0]])
    shape = (particles, limits.n_max, 5)
    x = lo + (hi - lo) * rng.random(shape)
    vel = np.zeros(shape)

    def score(p: Array) -> tuple[float, list[int]]:
        picks = _decode(c, clash, limits, p)
        return (evaluate(c, picks, f0).objective_j if picks else -np.inf), picks

    scored = [score(p) for p in x]
    own_best, own_val = x.copy(), np.array([s for s, _ in scored])
    g = int(np.argmax(own_val))
    best_val, best_picks = scored[g]
    for _ in range(iterations):
        r1, r2 = rng.random(shape), rng.random(shape)
        vel = inertia * vel + pull * r1 * (own_best - x) + pull * r2 * (own_best[g] - x)
        x = np.clip(x + vel, lo, hi)
        for i, p in enumerate(x):
            val, picks = score(p)
            if val > own_val[i]:
                own_val[i], own_best[i] = val, p
            if val > best_val:
                best_val, best_picks = val, picks
        g = int(np.argmax(own_val))
    if not best_picks:
        raise PlanningError("particle swarm found no feasible allocation")
    return evaluate(c, best_picks, f0)


def single_modality(c: CandidateSet, f0: Array, limits: Limits, sensor: int,
                    threshold: float) -> Allocation:
    """Alg. 1 with only ``sensor`` available (the other's cap set to zero)."""
    only = replace(limits, lidar_max=0) if sensor == CAMERA else replace(limits, camera_max=0)
    return greedy(c, f0, only, threshold=threshold)
