"""The paper's remaining planning figures (Sec. V-A), recomputed on this model.

- :func:`convergence`: the greedy's log det F and net marginal gain G against the number
  of UAVs (the paper's Fig. "Convergence of the greedy UAV-sensor allocation"), run past
  the stopping rule to N_max so the whole curve shows, with the pick where Alg. 1 stops.
- :func:`discretisation`: Alg. 1 on grids of coarser and finer azimuth and elevation steps
  (Fig. "Effect of Angular Discretization").
- :func:`noise_inflation`: Q_cam and Q_lidar scaled by 1.0 .. 2.0; Test A keeps the 1.0x
  formation, Test B re-runs Alg. 1 at each level (Fig. "Dual-track sensitivity").
- :func:`run_times`: Alg. 1 against Monte Carlo search and particle swarm as |V| grows
  (Fig. "Computational Efficiency Comparison"); the clock is an argument, so this module
  stays free of one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.planning.allocation import Allocation, evaluate, greedy
from gcs.planning.baselines import monte_carlo, particle_swarm
from gcs.planning.grid import CandidateSet, benchmark_points, candidates, default_candidates
from gcs.planning.planner import limits_of
from gcs.planning.sensors import LIDAR, prior_information
from gcs.planning.settings import PlanSettings

# The paper's readings (Sec. V-A text; its figures' images are not in the source).
PAPER = {
    "convergence": "log det F saturates with the number of UAVs and the net marginal gain "
                   "falls (submodularity); Alg. 1 stops at 6 UAVs (2 LiDAR + 4 cameras), "
                   "log det F = 16.48",
    "discretisation": "coarse steps (az 60 deg, el 30 deg) miss the optimum; 10 deg x 10 deg "
                      "balances cost and quality; the elevation step matters more than the "
                      "azimuth step",
    "noise": "log det F falls from 16.48 at 1.0x to 12.32 at 2.0x; Test A and Test B "
             "coincide; the allocation (2 LiDAR + 4 cameras) stays the same at every level",
    "run_time": "Alg. 1 2.3 s (log det F 16.48); PSO 3.5 s (about 16.44); Monte Carlo 20.0 s "
                "(a comparable sub-optimum)",
}

AZ_STEPS_DEG = (60.0, 30.0, 20.0, 10.0, 5.0)
EL_STEPS_DEG = (40.0, 30.0, 20.0, 10.0, 5.0)
NOISE_FACTORS = tuple(round(1.0 + 0.1 * k, 1) for k in range(11))
RUN_TIME_GRIDS = ((12, 5), (18, 9), (36, 19), (72, 19))  # (azimuths, elevations) at d = 10 m


def _mix(c: CandidateSet, a: Allocation) -> str:
    idx = np.array(a.chosen, dtype=np.int64)
    n_l = int(np.sum(c.sensor[idx] == LIDAR)) if idx.size else 0
    return f"{n_l}L+{idx.size - n_l}C"


@dataclass(frozen=True)
class Convergence:
    logdet_f: tuple[float, ...]
    """log det F after 0, 1, .., N_max picks (0: the prior alone)"""
    gains: tuple[float, ...]
    """net marginal gain G of pick 1 .. N_max"""
    sensors: tuple[str, ...]
    """the sensor of each pick"""
    stop: int
    """picks Alg. 1 keeps (the first whose gain is <= rho is not taken)"""
    threshold: float


def convergence(s: PlanSettings) -> Convergence:
    c = default_candidates(s)
    f0 = prior_information(s.prior.sigma_m)
    lim = limits_of(s)
    full = greedy(c, f0, lim, threshold=None, size=lim.n_max)
    lds = [float(np.linalg.slogdet(f0)[1])]
    lds += [evaluate(c, full.chosen[:k], f0).logdet_f for k in range(1, len(full.chosen) + 1)]
    stop = len(greedy(c, f0, lim, threshold=s.allocation.threshold).chosen)
    names = tuple("lidar" if c.sensor[v] == LIDAR else "camera" for v in full.chosen)
    return Convergence(tuple(lds), full.gains, names, stop, s.allocation.threshold)


@dataclass(frozen=True)
class GridCell:
    az_step_deg: float
    el_step_deg: float
    candidates: int
    logdet_f: float
    objective_j: float
    sensors: str


def discretisation(s: PlanSettings, az_steps: Sequence[float] = AZ_STEPS_DEG,
                   el_steps: Sequence[float] = EL_STEPS_DEG) -> list[GridCell]:
    """Alg. 1 on the default grid with each (azimuth, elevation) step."""
    f0 = prior_information(s.prior.sigma_m)
    out = []
    for az in az_steps:
        for el in el_steps:
            grid = s.grid.model_copy(update={"az_step_deg": az, "el_step_deg": el})
            c = default_candidates(s.model_copy(update={"grid": grid}))
            a = greedy(c, f0, limits_of(s), threshold=s.allocation.threshold)
            out.append(GridCell(az, el, c.size, a.logdet_f, a.objective_j, _mix(c, a)))
    return out


def inflated(s: PlanSettings, k: float) -> PlanSettings:
    """Settings with Q_cam and Q_lidar scaled by ``k`` (covariances, as the paper says)."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    sensors = s.sensors.model_copy(update={
        "camera": cam.model_copy(update={"noise_u_px2": k * cam.noise_u_px2,
                                         "noise_v_px2": k * cam.noise_v_px2}),
        "lidar": lid.model_copy(update={"noise_range_m2": k * lid.noise_range_m2,
                                        "noise_azimuth_deg2": k * lid.noise_azimuth_deg2,
                                        "noise_elevation_deg2": k * lid.noise_elevation_deg2})})
    return s.model_copy(update={"sensors": sensors})


@dataclass(frozen=True)
class NoiseLevel:
    factor: float
    fixed_logdet_f: float
    """Test A: the 1.0x allocation under the inflated noise"""
    reoptimised_logdet_f: float
    """Test B: Alg. 1 re-run under the inflated noise"""
    reoptimised_sensors: str
    same_allocation: bool
    """Test B chose the very candidates of 1.0x (same places, same sensors)"""


def noise_inflation(s: PlanSettings,
                    factors: Sequence[float] = NOISE_FACTORS) -> list[NoiseLevel]:
    f0 = prior_information(s.prior.sigma_m)
    lim = limits_of(s)
    base = greedy(default_candidates(s), f0, lim, threshold=s.allocation.threshold)
    out = []
    for k in factors:
        c = default_candidates(inflated(s, k))
        fixed = evaluate(c, base.chosen, f0)
        again = greedy(c, f0, lim, threshold=s.allocation.threshold)
        out.append(NoiseLevel(k, fixed.logdet_f, again.logdet_f, _mix(c, again),
                              tuple(sorted(again.chosen)) == tuple(sorted(base.chosen))))
    return out


@dataclass(frozen=True)
class RunTime:
    candidates: int
    method: str
    seconds: float
    logdet_f: float
    objective_j: float
    sensors: str


def run_times(s: PlanSettings, clock: Callable[[], float],
              grids: Sequence[tuple[int, int]] = RUN_TIME_GRIDS) -> list[RunTime]:
    """Alg. 1, Monte Carlo search and particle swarm (the paper's settings: 50 trials,
    30 particles x 50 iterations) on the spec's benchmark grids of growing size."""
    f0 = prior_information(s.prior.sigma_m)
    lim = limits_of(s)
    al = s.allocation
    out = []
    for n_az, n_el in grids:
        c = candidates(benchmark_points(n_az, n_el), s)
        def alg1(c: CandidateSet = c) -> Allocation:
            return greedy(c, f0, lim, threshold=al.threshold)

        def mc(c: CandidateSet = c) -> Allocation:
            return monte_carlo(c, f0, lim, al.monte_carlo_trials, al.monte_carlo_samples,
                               np.random.default_rng(al.seed))

        def pso(c: CandidateSet = c) -> Allocation:
            return particle_swarm(c, f0, lim, al.pso_particles, al.pso_iterations,
                                  np.random.default_rng(al.seed))

        runs = (("Alg. 1", alg1), ("Monte Carlo", mc), ("particle swarm", pso))
        for name, run in runs:
            t = clock()
            a = run()
            out.append(RunTime(c.size, name, clock() - t, a.logdet_f, a.objective_j,
                               _mix(c, a)))
    return out


@dataclass(frozen=True)
class PaperFigures:
    convergence: Convergence
    discretisation: list[GridCell]
    noise: list[NoiseLevel]
    run_times: list[RunTime]


def paper_figures(s: PlanSettings, clock: Callable[[], float]) -> PaperFigures:
    return PaperFigures(convergence(s), discretisation(s), noise_inflation(s),
                        run_times(s, clock))
