"""The flip formation (paper Sec. IV-B, Alg. 2): the sector heuristic and the exact search.

The central-symmetry flip moves a UAV to its antipode about the target, ``r -> -r``
(azimuth + pi, elevation negated). It leaves every per-UAV FIM, hence log det F,
unchanged. For a ground target the flip is reflected back above the plane:
``(r_x, r_y, r_z) -> (-r_x, -r_y, r_z)``, which changes F a little.

Problem P2: maximise Gamma over the 2^M flip patterns subject to every UAV's SINR >= the
floor and every pair >= d_sep apart. Two solvers:

- :func:`sector_search`, the paper's Alg. 2: UAVs binned by yaw into K sectors; in every
  sector that holds more than one UAV each UAV's flip is tried on the current best
  formation and kept when it is feasible and raises Gamma (flips accumulate).
- :func:`exact_search`: every pattern. Gamma of all 2^M patterns costs O(2^M N) by
  doubling (pattern bit i is UAV i); patterns are then checked for SINR and separation in
  chunks in order of falling Gamma, and the search stops after the first Gamma level that
  holds a feasible pattern (pruning). With an even number of directions, a pattern and its
  complement are congruent (a half turn about the vertical), so only half are visited.

When no pattern is feasible both return the pattern of largest minimum SINR that keeps
d_sep (ties: larger Gamma), flagged ``floor_met=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.comms import adjacency, received_power, squared_distances, uav_sinr_db
from gcs.planning.coverage import (
    Directions,
    footprints,
    gamma_from,
    intensity,
    pack_bits,
    popcount,
    search_directions,
)
from gcs.planning.coverage import gamma as coverage_gamma
from gcs.planning.sensors import Array, facing_yaw
from gcs.planning.settings import CommsSettings, CoverageSettings
from infoswarm.errors import PlanningError

Bools = npt.NDArray[np.bool_]
Words = npt.NDArray[np.uint64]
CHUNK = 4096
TABLE_WORDS = 1 << 20  # 8 MB: the largest table of covered-direction bitmasks all_gammas holds
TIE = 1e-9  # relative: Gammas (or SINRs) this close are equal for the tie-breaks


def flip(r: Array, pattern: Bools, ground: bool = False) -> Array:
    """Apply a flip pattern ``(..., M)`` to offsets ``(M, 3)`` -> ``(..., M, 3)``.

    Air: ``r -> -r``. Ground: ``(x, y, z) -> (-x, -y, z)``.
    """
    side = np.where(pattern, -1.0, 1.0)[..., None]
    up = np.ones_like(side) if ground else side
    out: Array = r * np.concatenate([side, side, up], axis=-1)
    return out


@dataclass(frozen=True)
class Problem:
    """One P2 instance: offsets from Alg. 1 and what constrains the flips."""

    r: Array
    hfov: Array
    reach: Array
    coverage: CoverageSettings
    comms: CommsSettings
    d_sep_m: float
    ground: bool = False
    dirs: Directions | None = None
    """directions Gamma is maximised on; None: coverage's search set (the fine one)"""

    @property
    def grid(self) -> Directions:
        return self.dirs or search_directions(self.coverage)


@dataclass(frozen=True)
class FlipResult:
    pattern: tuple[bool, ...]
    r: Array
    gamma: float
    sinr_min_db: float
    floor_met: bool
    separated: bool
    """every pair at least d_sep apart"""
    evaluated: int
    """how many patterns had their SINR and separation evaluated"""


def check_batch(p: Problem, pos: Array, separated_only: bool = False) -> tuple[Array, Bools]:
    """Minimum UAV SINR (dB) and separation held, for formations ``(B, M, 3)``.

    ``separated_only`` skips the SINR of formations that break d_sep (reported -inf).
    """
    d2 = squared_distances(pos)
    m = pos.shape[-2]
    off = ~np.eye(m, dtype=bool)
    sep_ok = np.all(np.where(off, d2, np.inf) >= p.d_sep_m**2 * (1 - 1e-12), axis=(-1, -2))
    if m < 2:
        return np.full(pos.shape[0], np.inf), sep_ok
    rows = np.flatnonzero(sep_ok) if separated_only else np.arange(pos.shape[0])
    sinr = np.full(pos.shape[0], -np.inf)
    if rows.size:
        per = uav_sinr_db(received_power(d2[rows], p.comms), adjacency(pos[rows], d2[rows]),
                          p.comms)
        sinr[rows] = per.min(axis=-1)
    return sinr, sep_ok


def _result(p: Problem, pattern: Bools, evaluated: int,
            known_gamma: float | None = None) -> FlipResult:
    pos = flip(p.r, pattern, p.ground)
    sinr_min, sep_ok = check_batch(p, pos[None])
    g = (float(coverage_gamma(pos, p.hfov, p.reach, p.coverage, p.grid))
         if known_gamma is None else known_gamma)
    return FlipResult(tuple(bool(b) for b in pattern), pos, g, float(sinr_min[0]),
                      bool(sinr_min[0] >= p.comms.sinr_min_db - 1e-9), bool(sep_ok[0]),
                      evaluated)


def sector_of(r: Array, sectors: int) -> npt.NDArray[np.int64]:
    """The paper's sector of each UAV: floor((yaw mod 2 pi) / (2 pi / K))."""
    theta = np.mod(facing_yaw(r), 2 * np.pi)
    return np.minimum((theta // (2 * np.pi / sectors)).astype(np.int64), sectors - 1)


def sector_search(p: Problem, sectors: int) -> FlipResult:
    """Alg. 2 as the paper gives it (plus the separation constraint)."""
    m = p.r.shape[0]
    best = np.zeros(m, dtype=bool)
    pos = flip(p.r, best, p.ground)
    best_gamma = float(coverage_gamma(pos, p.hfov, p.reach, p.coverage, p.grid))
    sector = sector_of(p.r, sectors)
    evaluated = 0
    for k in range(sectors):
        members = np.flatnonzero(sector == k)
        if members.size < 2:
            continue
        for i in members:
            trial = best.copy()
            trial[i] = not trial[i]
            pos = flip(p.r, trial, p.ground)
            sinr_min, sep_ok = check_batch(p, pos[None])
            evaluated += 1
            g = float(coverage_gamma(pos, p.hfov, p.reach, p.coverage, p.grid))
            if sep_ok[0] and sinr_min[0] >= p.comms.sinr_min_db - 1e-9 and g > best_gamma:
                best, best_gamma = trial, g
    return _result(p, best, evaluated)


def _patterns(indices: npt.NDArray[np.int64], m: int) -> Bools:
    return ((indices[:, None] >> np.arange(m)) & 1).astype(bool)


def _doubling(b0: Words, b1: Words, t0: Array, t1: Array) -> tuple[Words, Array]:
    """Covered bitmasks and summed intensities of every side pattern of these UAVs."""
    m = b0.shape[0]
    covered = np.zeros((1 << m, b0.shape[1]), dtype=np.uint64)
    total = np.zeros(1 << m)
    for i in range(m):
        size = 1 << i
        covered[size:2 * size] = covered[:size] | b1[i]
        covered[:size] |= b0[i]
        total[size:2 * size] = total[:size] + t1[i]
        total[:size] += t0[i]
    return covered, total


def all_gammas(p: Problem) -> Array:
    """Gamma of every flip pattern on ``p.grid``, index bit i = UAV i flipped, (2^M,).

    Gamma = (covered directions / N) * (sum of every UAV's intensity / N): the covered set
    is an OR of per-UAV bitmasks and the intensity a sum (:func:`footprints`, each UAV's
    two sides computed once). The patterns of the low bits and of the high bits are each
    built by doubling; every high pattern is then one OR with the low table, so memory is
    O(2^k W) (W = N / 64 words, 2^k W <= ``TABLE_WORDS``), never O(2^M N).
    """
    m = p.r.shape[0]
    n = p.grid.n
    if n % 2 == 0:  # a flip turns the azimuth by pi: N / 2 directions, the range kept
        q = intensity(p.r, p.hfov, p.reach, p.coverage, p.grid)
        lit = q > 0
        b0, b1 = pack_bits(lit), pack_bits(np.roll(lit, n // 2, axis=1))
        t0 = t1 = q.sum(axis=1)
    else:
        both = np.concatenate([p.r, flip(p.r, np.ones(m, bool), p.ground)])
        bits, tot = footprints(both, np.tile(p.hfov, 2), np.tile(p.reach, 2), p.coverage,
                               p.grid)
        b0, b1, t0, t1 = bits[:m], bits[m:], tot[:m], tot[m:]
    k = min(m, max(1, int(math.log2(max(2, TABLE_WORDS // b0.shape[1])))))
    low_cov, low_tot = _doubling(b0[:k], b1[:k], t0[:k], t1[:k])
    high_cov, high_tot = _doubling(b0[k:], b1[k:], t0[k:], t1[k:])
    out = np.empty(1 << m)
    for h in range(high_cov.shape[0]):
        count = popcount(low_cov | high_cov[h])
        out[h << k:(h + 1) << k] = gamma_from(count, low_tot + high_tot[h], p.grid.n)
    return out


def _pick(mask: Bools, first: Array, second: Array, flips: npt.NDArray[np.int64],
          index: npt.NDArray[np.int64]) -> int:
    """Among ``mask``: the largest ``first`` (relative tolerance TIE), then the largest
    ``second`` (same tolerance), then fewer flips, then the lower index; -1 if none."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return -1
    for key in (first, second):
        top = key[idx].max()
        idx = idx[key[idx] >= top - TIE * max(1.0, abs(top))]
    return int(idx[np.lexsort((index[idx], flips[idx]))[0]])


def exact_search(p: Problem, max_uavs: int = 20) -> FlipResult:
    """P2 over every flip pattern, pruned by Gamma level; see the module docstring."""
    m = p.r.shape[0]
    if m > max_uavs:
        raise PlanningError(f"the exact flip search is capped at formation.exact_max_uavs = "
                            f"{max_uavs} UAVs; Alg. 1 chose {m}")
    gammas = all_gammas(p)
    index = np.arange(gammas.size, dtype=np.int64)
    if p.grid.n % 2 == 0 and m > 1:
        index = index[index < (1 << (m - 1))]  # the complement is congruent
    order = index[np.argsort(-gammas[index], kind="stable")]
    floor = p.comms.sinr_min_db - 1e-9
    seen: list[tuple[npt.NDArray[np.int64], Array, Bools]] = []  # (patterns, SINR, d_sep)
    best_gamma = -np.inf  # largest Gamma of a feasible pattern so far
    for start in range(0, order.size, CHUNK):
        chunk = order[start:start + CHUNK]
        if gammas[chunk[0]] < best_gamma - TIE * max(1.0, abs(best_gamma)):
            break  # every later pattern has less coverage than a feasible one
        sinr_min, sep_ok = check_batch(p, flip(p.r, _patterns(chunk, m), p.ground),
                                       separated_only=True)
        seen.append((chunk, sinr_min, sep_ok))
        feasible = sep_ok & (sinr_min >= floor)
        if feasible.any():
            best_gamma = max(best_gamma, float(gammas[chunk][feasible].max()))
    done = np.concatenate([c for c, _, _ in seen])
    sinr = np.concatenate([x for _, x, _ in seen])
    sep = np.concatenate([x for _, _, x in seen])
    flips = np.bitwise_count(done.astype(np.uint64)).astype(np.int64)
    g = gammas[done]
    chosen = _pick(sep & (sinr >= floor), g, sinr, flips, done)
    if chosen < 0:  # the floor cannot be met: the best minimum SINR that keeps d_sep
        chosen = _pick(sep, sinr, g, flips, done)
    pattern = done[chosen] if chosen >= 0 else 0  # nothing keeps d_sep: Alg. 1's, flagged
    return _result(p, _patterns(np.array([pattern]), m)[0], int(done.size),
                   float(gammas[pattern]))

