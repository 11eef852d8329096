"""The allocation comparison: Alg. 1 against single modalities and search baselines.

Run times need a clock; this module stays free of one by taking ``clock`` (seconds, e.g.
``time.perf_counter``) as an argument.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.planning.allocation import Allocation, greedy, local_search
from gcs.planning.baselines import exhaustive, monte_carlo, particle_swarm, single_modality
from gcs.planning.grid import CandidateSet, candidates, grid_points
from gcs.planning.planner import limits_of
from gcs.planning.sensors import CAMERA, LIDAR, prior_information
from gcs.planning.settings import PlanSettings
from infoswarm.errors import PlanningError


@dataclass(frozen=True)
class AllocationRow:
    method: str
    grid: str
    candidates: int
    n_camera: int
    n_lidar: int
    logdet_f: float
    objective_j: float
    seconds: float
    note: str = ""

    @property
    def sensors(self) -> str:
        return f"{self.n_lidar}L+{self.n_camera}C"


def _row(method: str, grid: str, c: CandidateSet, run: Callable[[], Allocation],
         clock: Callable[[], float]) -> AllocationRow:
    start = clock()
    try:
        a = run()
    except PlanningError as exc:
        return AllocationRow(method, grid, c.size, 0, 0, float("nan"), float("nan"),
                             clock() - start, str(exc))
    idx = np.array(a.chosen, dtype=np.int64)
    return AllocationRow(method, grid, c.size, int(np.sum(c.sensor[idx] == CAMERA)),
                         int(np.sum(c.sensor[idx] == LIDAR)), a.logdet_f, a.objective_j,
                         clock() - start)


def compare_allocations(s: PlanSettings, clock: Callable[[], float]) -> list[AllocationRow]:
    """Rows of the second report table, in the order they are printed."""
    f0 = prior_information(s.prior.sigma_m)
    lim = limits_of(s)
    al = s.allocation
    rho = al.threshold
    v = candidates(grid_points(s.grid), s)
    small = candidates(grid_points(s.exhaustive_grid), s)
    rows = [
        _row("Alg. 1 (multimodal)", "default", v,
             lambda: greedy(v, f0, lim, threshold=rho), clock),
        _row("Alg. 1, camera only", "default", v,
             lambda: single_modality(v, f0, lim, CAMERA, rho), clock),
        _row("Alg. 1, LiDAR only", "default", v,
             lambda: single_modality(v, f0, lim, LIDAR, rho), clock),
        _row("Alg. 1 + local search (beyond paper)", "default", v,
             lambda: local_search(v, f0, lim, greedy(v, f0, lim, threshold=rho)), clock),
        _row("Monte Carlo", "default", v,
             lambda: monte_carlo(v, f0, lim, al.monte_carlo_trials, al.monte_carlo_samples,
                                 np.random.default_rng(al.seed)), clock),
        _row("particle swarm", "default", v,
             lambda: particle_swarm(v, f0, lim, al.pso_particles, al.pso_iterations,
                                    np.random.default_rng(al.seed)), clock),
    ]
    if small.r.shape[0] == 0:  # e.g. a FOV margin leaves none of its points: no small rows
        return rows
    return [
        *rows,
        _row("Alg. 1 (multimodal)", "small", small,
             lambda: greedy(small, f0, lim, threshold=rho), clock),
        _row("Alg. 1 + local search (beyond paper)", "small", small,
             lambda: local_search(small, f0, lim, greedy(small, f0, lim, threshold=rho)),
             clock),
        _row("exhaustive", "small", small, lambda: exhaustive(small, f0, lim), clock),
    ]
