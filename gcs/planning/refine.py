"""Refinement beyond the paper: single-UAV moves to other points of V.

On this model the flips are a small space and Alg. 1 has many near-ties, so a formation
with the same information and better geometry usually exists elsewhere in V. Starting from
a flip formation, each round evaluates, in one batch, every move of one UAV to another
candidate of V with the same sensor, and keeps the best move by

    (SINR floor met, Gamma, minimum SINR)     (lexicographic, larger is better)

among the moves that keep log det F within ``refine_logdet_tolerance`` (relative) of the
reference (Alg. 1's), every pair ``d_sep`` apart and one UAV per grid point. It stops when
no move improves the key or after ``refine_max_moves`` moves. log det F of a move is a rank
update of the current F; Gamma a difference of per-direction intensities; the SINR is
evaluated with the graph of each moved formation.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.planning.comms import adjacency, received_power, squared_distances, uav_sinr_db
from gcs.planning.coverage import gamma_of, intensity, sensor_fov
from gcs.planning.grid import CandidateSet
from gcs.planning.sensors import Array, fisher, logdet, prior_information, whitened_jacobians
from gcs.planning.settings import PlanSettings

Key = tuple[bool, float, float]


def _sinr_min(pos: Array, s: PlanSettings) -> Array:
    d2 = squared_distances(pos)
    out: Array = uav_sinr_db(received_power(d2, s.comms), adjacency(pos), s.comms).min(-1)
    return out


def refine(r0: Array, sensor: npt.NDArray[np.int8], pool: CandidateSet, s: PlanSettings,
           target_logdet: float) -> Array:
    """Offsets of the refined formation (same sensors, same order as ``r0``)."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    floor = s.comms.sinr_min_db - 1e-9
    tol = s.formation.refine_logdet_tolerance
    need = target_logdet - tol * abs(target_logdet)
    d_sep2 = s.allocation.d_sep_m**2 * (1 - 1e-12)
    m = r0.shape[0]
    hfov, reach = sensor_fov(sensor, s)
    pool_hfov, pool_reach = sensor_fov(pool.sensor, s)
    q_pool = intensity(pool.r, pool_hfov, pool_reach, s.coverage)  # (n, N)
    f0 = prior_information(s.prior.sigma_m)

    r = r0.copy()
    f_uav = fisher(whitened_jacobians(r, sensor, cam, lid))
    q_uav = intensity(r, hfov, reach, s.coverage)
    sinr0 = float(_sinr_min(r[None], s)[0])
    key: Key = (sinr0 >= floor, round(float(gamma_of(q_uav.sum(0))), 10), sinr0)
    for _ in range(s.formation.refine_max_moves):
        f_total = f0 + f_uav.sum(axis=0)
        phi = q_uav.sum(axis=0)
        ui, vi = np.nonzero(sensor[:, None] == pool.sensor[None, :])  # all moves (i -> v)
        ld = logdet(f_total - f_uav[ui] + pool.f[vi])
        gap2 = np.sum((pool.r[vi][:, None, :] - r[None, :, :]) ** 2, axis=-1)  # (B, M)
        gap2[np.arange(ui.size), ui] = np.inf  # the moved UAV leaves its own place
        ok = (ld >= need) & np.all(gap2 >= d_sep2, axis=1) & np.all(gap2 > 1e-12, axis=1)
        ui, vi = ui[ok], vi[ok]
        if ui.size == 0:
            break
        gam = np.round(gamma_of(phi - q_uav[ui] + q_pool[vi]), 10)
        pos = np.broadcast_to(r, (ui.size, m, 3)).copy()
        pos[np.arange(ui.size), ui] = pool.r[vi]
        sinr = _sinr_min(pos, s)
        met = sinr >= floor
        best = int(np.lexsort((sinr, gam, met))[-1])
        cand: Key = (bool(met[best]), float(gam[best]), float(sinr[best]))
        if cand <= key or (cand[:2] == key[:2] and cand[2] <= key[2] + 1e-9):
            break
        i, v = int(ui[best]), int(vi[best])
        r[i] = pool.r[v]
        f_uav[i] = pool.f[v]
        q_uav[i] = q_pool[v]
        key = cand
    return r
