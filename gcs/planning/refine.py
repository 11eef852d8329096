"""Refinement beyond the paper: search past the flips for better geometry at the same F.

On this model the flips are a small space and Alg. 1 has many near-ties, so formations
with the same information and better coverage and links exist elsewhere. The refinement
keeps the sensors and searches a candidate pool: the grid of V with a finer azimuth step
(``formation.refine_az_step_deg``, default 5 deg, half the spacing of the coverage
directions, so a UAV can sit midway between two directions).

Starts: the exact flip formation, and the best ``refine_starts`` of the uniform enclosure
turned by every multiple of the pool's azimuth step over one spacing, each snapped to the
pool (every UAV to the nearest free candidate of its sensor).

Climbing: each round evaluates, in one batch, every move of one UAV to another pool
candidate with the same sensor and takes the best by a lexicographic key (larger is
better): phase A ``(SINR floor met, Gamma, minimum SINR)``, from every start; phase B,
from phase A's best, ``(SINR floor met, Gamma above the uniform enclosure's, soft minimum
SINR, Gamma)``. Only moves that keep log det F within ``refine_logdet_tolerance``
(relative) of the reference (Alg. 1's), every pair ``d_sep`` apart and one UAV per point
are considered; a climb stops when no move improves its key or after
``refine_max_moves``. log det F of a move is a rank update of the current F, Gamma a
difference of per-direction intensities, the SINR that of each moved formation's graph.

Gamma is on the search directions (:func:`gcs.planning.coverage.search_directions`: the
fine 3600, so a gain from field-of-view edges landing on the paper's 36 directions is not
a gain). Answer: see :func:`refine` (the best formation that dominates the uniform
enclosure, or the uniform enclosure itself when nothing does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.allocation import exclude_after_pick
from gcs.planning.comms import adjacency, received_power, squared_distances, uav_sinr_db
from gcs.planning.coverage import footprints, gamma_from, popcount, search_directions, sensor_fov
from gcs.planning.enclosure import uniform_enclosure
from gcs.planning.grid import CandidateSet, candidates, grid_points
from gcs.planning.sensors import Array, fisher, logdet, prior_information, whitened_jacobians
from gcs.planning.settings import PlanSettings

Key = tuple[float, float, float, float]
SOFT_DB = 0.5  # phase B's soft minimum temperature, dB
WORST: Key = (-math.inf, -math.inf, -math.inf, -math.inf)


@dataclass(frozen=True)
class Refined:
    r: Array
    start: str
    """how the answer was found (which start, which phase), for the report"""
    moves: int


def refine_pool(s: PlanSettings, above_only: bool) -> CandidateSet:
    """The grid of V with the refinement's azimuth step."""
    grid = s.grid.model_copy(update={"az_step_deg": s.formation.refine_az_step_deg})
    pts = grid_points(grid)
    if above_only:
        pts = pts[pts[:, 2] >= -1e-9]
    return candidates(pts, s)


def _sinr_min(pos: Array, s: PlanSettings, soft_db: float = 0.0) -> Array:
    """Minimum UAV SINR (dB) of each formation; with ``soft_db`` > 0 a soft minimum
    (``-t log sum exp(-x / t)``), which rewards raising the second-worst UAV too."""
    d2 = squared_distances(pos)
    per = uav_sinr_db(received_power(d2, s.comms), adjacency(pos, d2), s.comms)
    lo: Array = per.min(-1)
    if soft_db <= 0:
        return lo
    out: Array = lo - soft_db * np.log(np.exp(-(per - lo[..., None]) / soft_db).sum(-1))
    return out


def snap(r: Array, sensor: npt.NDArray[np.int8], pool: CandidateSet,
         d_sep_m: float) -> Array | None:
    """Each UAV, in order, to the nearest free candidate of its sensor; None if none is."""
    free = np.ones(pool.size, dtype=bool)
    out = r.copy()
    for i in range(r.shape[0]):
        gap = np.where(free & (pool.sensor == sensor[i]),
                       np.sum((pool.r - r[i]) ** 2, axis=1), np.inf)
        v = int(np.argmin(gap))
        if not np.isfinite(gap[v]):
            return None
        out[i] = pool.r[v]
        exclude_after_pick(pool, free, v, d_sep_m)
    return out


def _turn(r: Array, angle: float) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    out: Array = r @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return out


class _Climber:
    """Hill-climbing on the refinement key for one sensor set and pool.

    Keys compare lexicographically, larger better. Phase A (``goal`` None):
    ``(floor met, Gamma, min SINR, 0)``. Phase B: ``(floor met, Gamma >= goal, min SINR,
    Gamma)``: the minimum SINR rises while Gamma stays at or above the goal.
    """

    def __init__(self, sensor: npt.NDArray[np.int8], pool: CandidateSet, s: PlanSettings,
                 target_logdet: float) -> None:
        self.sensor, self.pool, self.s = sensor, pool, s
        self.floor = s.comms.sinr_min_db - 1e-9
        tol = s.formation.refine_logdet_tolerance
        self.need = target_logdet - tol * abs(target_logdet)
        self.d_sep2 = s.allocation.d_sep_m**2 * (1 - 1e-12)
        self.hfov, self.reach = sensor_fov(sensor, s)
        p_hfov, p_reach = sensor_fov(pool.sensor, s)
        self.dirs = search_directions(s.coverage)
        self.bits_pool, self.tot_pool = footprints(pool.r, p_hfov, p_reach, s.coverage,
                                                   self.dirs)
        self.f0 = prior_information(s.prior.sigma_m)
        self.moves_of = np.nonzero(sensor[:, None] == pool.sensor[None, :])  # (i, v) pairs

    def logdet_of(self, r: Array) -> float:
        cam, lid = self.s.sensors.camera, self.s.sensors.lidar
        return float(logdet(self.f0 + fisher(whitened_jacobians(r, self.sensor, cam, lid))
                            .sum(axis=0)))

    def gamma_of(self, r: Array) -> float:
        """Gamma on the search directions (rounded, so that ties are ties)."""
        bits, tot = footprints(r, self.hfov, self.reach, self.s.coverage, self.dirs)
        union = np.bitwise_or.reduce(bits, axis=0)
        return round(float(gamma_from(popcount(union), tot.sum(), self.dirs.n)), 10)

    def _keys(self, sinr: Array, gam: Array, goal: float | None) -> tuple[Array, ...]:
        met = (sinr >= self.floor).astype(float)
        sinr = np.round(sinr, 9)
        if goal is None:
            return met, gam, sinr, np.zeros_like(gam)
        return met, (gam >= goal).astype(float), sinr, gam

    def key(self, r: Array, goal: float | None = None) -> Key:
        if self.logdet_of(r) < self.need:
            return WORST
        soft = SOFT_DB if goal is not None else 0.0
        keys = self._keys(_sinr_min(r[None], self.s, soft), np.array([self.gamma_of(r)]), goal)
        return tuple(float(k[0]) for k in keys)  # type: ignore[return-value]

    def climb(self, r0: Array, goal: float | None = None) -> tuple[Array, Key, int]:
        cam, lid, pool, s = self.s.sensors.camera, self.s.sensors.lidar, self.pool, self.s
        r = r0.copy()
        m = r.shape[0]
        f_uav = fisher(whitened_jacobians(r, self.sensor, cam, lid))
        bits, tot = footprints(r, self.hfov, self.reach, s.coverage, self.dirs)
        key = self.key(r, goal)
        moves = 0
        while moves < s.formation.refine_max_moves:
            ui, vi = self.moves_of
            ld = logdet(self.f0 + f_uav.sum(axis=0) - f_uav[ui] + pool.f[vi])
            gap2 = np.sum((pool.r[vi][:, None, :] - r[None, :, :]) ** 2, axis=-1)  # (B, M)
            gap2[np.arange(ui.size), ui] = np.inf  # the moved UAV leaves its own place
            ok = (ld >= self.need) & np.all(gap2 >= self.d_sep2, axis=1)
            ok &= np.all(gap2 > 1e-12, axis=1)
            ui, vi = ui[ok], vi[ok]
            if ui.size == 0:
                break
            others = np.stack([np.bitwise_or.reduce(np.delete(bits, i, axis=0), axis=0)
                               for i in range(m)])  # (M, W): every UAV but i
            count = popcount(others[ui] | self.bits_pool[vi])
            gam = np.round(gamma_from(count, tot.sum() - tot[ui] + self.tot_pool[vi],
                                      self.dirs.n), 10)
            pos = np.broadcast_to(r, (ui.size, m, 3)).copy()
            pos[np.arange(ui.size), ui] = pool.r[vi]
            keys = self._keys(_sinr_min(pos, s, SOFT_DB if goal is not None else 0.0), gam,
                              goal)
            best = int(np.lexsort(tuple(reversed(keys)))[-1])
            cand: Key = tuple(float(k[best]) for k in keys)  # type: ignore[assignment]
            if cand <= key:
                break
            i, v = int(ui[best]), int(vi[best])
            r[i], f_uav[i] = pool.r[v], pool.f[v]
            bits[i], tot[i] = self.bits_pool[v], self.tot_pool[v]
            key = cand
            moves += 1
        return r, key, moves


def refine(start: Array, sensor: npt.NDArray[np.int8], pool: CandidateSet, s: PlanSettings,
           target_logdet: float, uniform: Array) -> Refined:
    """The refined formation (same sensors and slot order as ``start``).

    ``uniform`` is the uniform enclosure the result is measured against. Phase A climbs
    from every start; the best result (key, then log det F) goes through phase B with the
    goal of keeping Gamma above the uniform enclosure's. The answer is the formation, among
    the climbs' results and the starts, that dominates the uniform enclosure (larger Gamma,
    minimum SINR at least as large, floor met, or equal Gamma and larger minimum SINR) with
    the largest Gamma, then minimum SINR; if none does, the uniform enclosure itself when it
    keeps log det F and the floor (a formation is never recommended on a gain that is not
    there), else phase B's result.
    """
    climber = _Climber(sensor, pool, s, target_logdet)
    m = start.shape[0]
    step = math.radians(s.formation.refine_az_step_deg)
    turns = max(1, math.ceil((2 * math.pi / m) / step - 1e-9))
    seeds: list[tuple[Key, int, str, Array]] = []
    rings: list[tuple[str, Array]] = []
    for k in range(turns):
        turned = _turn(uniform_enclosure(start), k * step)
        rings.append((f"uniform enclosure turned {math.degrees(k * step):g} deg", turned))
        snapped = snap(turned, sensor, pool, s.allocation.d_sep_m)
        if snapped is not None:
            seeds.append((climber.key(snapped), -k, rings[-1][0] + ", snapped", snapped))
    seeds.sort(key=lambda t: (t[0], t[1]), reverse=True)
    chosen = [(climber.key(start), 0, "flip formation", start)]
    chosen += [t for t in seeds if t[0] != WORST][: s.formation.refine_starts]
    results: list[tuple[str, Array, int]] = []
    best: tuple[Key, float, Array, str, int] | None = None
    for _, _, name, r0 in chosen:
        r, key, moves = climber.climb(r0)
        results.append((f"climb from the {name}", r, moves))
        if key != WORST and (best is None or (key, climber.logdet_of(r)) > best[:2]):
            best = (key, climber.logdet_of(r), r, name, moves)
    if best is None:
        return Refined(start, "flip formation (no start keeps log det F)", 0)
    _, _, r_a, name, moves_a = best
    g_u = climber.gamma_of(uniform)
    r_b, _, moves_b = climber.climb(r_a, goal=min(g_u + 1e-9, climber.gamma_of(r_a)))
    results.insert(0, (f"climb from the {name}, then phase B", r_b, moves_a + moves_b))
    results += [(n, r, 0) for n, r in rings]
    s_u = float(_sinr_min(uniform[None], s)[0])
    winners = []
    for n, r, moves in results:
        key = climber.key(r)
        if key == WORST or not key[0] or key[1] < g_u - 1e-9 or key[2] < s_u - 1e-9:
            continue
        if key[1] > g_u + 1e-9 or key[2] > s_u + 1e-9:  # strictly better on one, not worse
            winners.append(((key[1], key[2], climber.logdet_of(r)), n, r, moves))
    if winners:
        _, n, r, moves = max(winners, key=lambda t: t[0])
        return Refined(r, n, moves)
    u_key = climber.key(uniform)
    if u_key != WORST and u_key[0]:
        return Refined(uniform.copy(), "the uniform enclosure itself: no formation found "
                       "beats it on Gamma or minimum SINR without losing on the other", 0)
    return Refined(r_b, f"climb from the {name}, then phase B", moves_a + moves_b)
