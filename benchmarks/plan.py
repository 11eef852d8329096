"""Planner speed and quality against the issue's targets (paper's figures in brackets).

    .venv/bin/python benchmarks/plan.py [--repeat N]

Prints medians (and p90) of wall-clock times on this machine, the growth of Alg. 1 with
|V|, and greedy's objective against exhaustive search, particle swarm and Monte Carlo.
The candidate set (Jacobians, FIMs) is built once per grid and not timed: Alg. 1 is.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from gcs.planning import PlanSettings
from gcs.planning.allocation import Limits, greedy, local_search
from gcs.planning.baselines import exhaustive, monte_carlo, particle_swarm
from gcs.planning.checks import subjects_of
from gcs.planning.coverage import Directions, fine_directions, paper_directions, sensor_fov
from gcs.planning.coverage import gamma as coverage_gamma
from gcs.planning.formation import exact_search, sector_search
from gcs.planning.grid import benchmark_points, candidates, default_candidates, grid_points
from gcs.planning.montecarlo import ranking, scan_check
from gcs.planning.planner import Formation, flip_problem, limits_of, plan_formation
from gcs.planning.sensors import logdet, prior_information


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median and 90th percentile of ``repeat`` runs, seconds (after one warm-up run)."""
    fn()
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    runs.sort()
    return statistics.median(runs), runs[min(len(runs) - 1, int(0.9 * len(runs)))]


def row(name: str, median: float, p90: float, target: str, ok: bool, paper: str) -> None:
    print(f"| {name:<38} | {1e3 * median:>10.2f} | {1e3 * p90:>9.2f} | {target:<12} | "
          f"{'yes' if ok else 'NO':<4} | {paper:<10} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    s = PlanSettings()
    f0 = prior_information(s.prior.sigma_m)
    lim = limits_of(s)
    rho = s.allocation.threshold

    print("## Speed (this machine, 2 cores shared)\n")
    print("| what | median ms | p90 ms | target | met | paper |")
    print("|---|---|---|---|---|---|")
    sizes = {}
    for label, n_az, n_el, target_s, paper in (
        ("Alg. 1, |V| = 1368 (benchmark grid)", 36, 19, 0.005, "2.30 s"),
        ("Alg. 1, |V| = 10,000", 100, 50, None, ""),
        ("Alg. 1, |V| = 100,000", 250, 200, 1.0, ""),
    ):
        v = candidates(benchmark_points(n_az, n_el), s)
        reps = args.repeat if v.size < 50_000 else max(3, args.repeat // 3)
        med, p90 = timed(lambda v=v: greedy(v, f0, lim, threshold=rho), reps)
        sizes[v.size] = (med, len(greedy(v, f0, lim, threshold=rho).chosen))
        row(f"{label} [{v.size}]", med, p90, f"<= {1e3 * target_s:g} ms" if target_s else
            "linear", target_s is None or med <= target_s, paper)

    alg1 = greedy(default_candidates(s), f0, lim, threshold=rho)
    v = default_candidates(s)
    six = Formation(v.r[np.array(alg1.chosen)], v.sensor[np.array(alg1.chosen)])
    big = greedy(v, f0, Limits(16, s.allocation.d_sep_m), threshold=-math.inf)
    sixteen = Formation(v.r[np.array(big.chosen)], v.sensor[np.array(big.chosen)])
    p6, p16 = flip_problem(six, s), flip_problem(sixteen, s)
    med, p90 = timed(lambda: sector_search(p6, s.formation.sectors), args.repeat)
    row("Alg. 2 sector heuristic, M = 6", med, p90, "", True, "1.13 s")
    med, p90 = timed(lambda: exact_search(p6), args.repeat)
    row("Alg. 2 exact, M = 6 (64 patterns)", med, p90, "<= 2 ms", med <= 0.002, "")
    med, p90 = timed(lambda: exact_search(p16), max(3, args.repeat // 3))
    res16 = exact_search(p16)
    row(f"Alg. 2 exact, M = 16 ({res16.evaluated} of 65,536 checked)", med, p90, "<= 1000 ms",
        med <= 1.0, "")
    worst = replace(p16, comms=s.comms.model_copy(update={"sinr_min_db": 60.0}))
    med, p90 = timed(lambda: exact_search(worst), max(3, args.repeat // 3))
    row("Alg. 2 exact, M = 16, floor unreachable (all 32,768)", med, p90, "<= 1000 ms",
        med <= 1.0, "")
    paper6 = replace(p6, dirs=paper_directions(s.coverage))
    paper16 = replace(p16, dirs=paper_directions(s.coverage))
    med, p90 = timed(lambda: exact_search(paper6), args.repeat)
    row("  same, M = 6, paper's 36 directions", med, p90, "", True, "")
    med, p90 = timed(lambda: exact_search(paper16), max(3, args.repeat // 3))
    row("  same, M = 16, paper's 36 directions", med, p90, "", True, "")
    print(f"\n(Alg. 2 maximises Gamma on N_fine = {s.coverage.fine_directions} cell-centred "
          "directions; the rows marked 'paper's 36' are the same search on the paper's grid)")

    print("\n## The checks of issue 9 (one run each)\n")
    t = time.perf_counter()
    result = plan_formation(s)
    t_plan = time.perf_counter() - t
    subjects = subjects_of(result)
    t = time.perf_counter()
    scans = scan_check(subjects, s)
    t_mc = time.perf_counter() - t
    ratio = np.array([r.rmse_ratio for r in scans])
    rk = ranking(scans)
    print(f"plan_formation (all variants, refinement on N_fine): {t_plan:.2f} s")
    print(f"Monte Carlo check, {len(subjects)} formations x {s.scan_check.scans} scans: "
          f"{t_mc:.2f} s (target: seconds); RMSE / sqrt(trace F^-1) "
          f"{ratio.min():.3f}..{ratio.max():.3f} (target within 10%: "
          f"{'yes' if np.all(np.abs(ratio - 1) <= 0.1) else 'NO'}); Spearman(log det F, "
          f"-empirical log det) {rk.spearman_logdet:.4f}")
    worst = 0.0
    for f in result.formations.values():
        hfov, reach = sensor_fov(f.sensor, s)
        g360 = float(coverage_gamma(f.r, hfov, reach, s.coverage, Directions(360, True)))
        g_fine = float(coverage_gamma(f.r, hfov, reach, s.coverage,
                                      fine_directions(s.coverage)))
        worst = max(worst, abs(g360 - g_fine) / g_fine)
    print(f"fine Gamma, largest relative gap 360 vs {s.coverage.fine_directions} directions "
          f"over the report's formations: {100 * worst:.4f}% (target <= 1%)")

    dense = sorted(sizes)
    per = [sizes[k][0] / k / sizes[k][1] for k in dense]
    print("\nAlg. 1 growth: time per candidate per pick (ns): "
          + ", ".join(f"|V|={k}: {1e9 * p:.1f}" for k, p in zip(dense, per, strict=True))
          + f"; 100,000 / 1368 time ratio {sizes[dense[-1]][0] / sizes[dense[0]][0]:.1f} "
          f"for a size ratio {dense[-1] / dense[0]:.1f}")

    print("\n## Quality (same objective J, same constraints)\n")
    small = candidates(grid_points(s.exhaustive_grid), s)
    g_small = greedy(small, f0, lim, threshold=rho)
    ex = exhaustive(small, f0, lim)
    print(f"small grid |V| = {small.size}: greedy J = {g_small.objective_j:.3f}, exhaustive "
          f"J = {ex.objective_j:.3f}, ratio {g_small.objective_j / ex.objective_j:.4f} "
          f"(target >= 0.95)")
    ls_small = local_search(small, f0, lim, g_small)
    print(f"  Alg. 1 + local search (beyond paper): J = {ls_small.objective_j:.3f}, ratio "
          f"{ls_small.objective_j / ex.objective_j:.4f}")
    base = float(logdet(f0))
    for k in (2, 3, 4, 5, 6):
        gk = greedy(small, f0, lim, threshold=None, with_costs=False, size=k)
        ek = exhaustive(small, f0, lim, size=k)
        print(f"  |U| = {k}: f ratio above log det F0 "
              f"{(gk.logdet_f - base) / (ek.logdet_f - base):.4f} (bound 0.632), "
              f"log det F greedy {gk.logdet_f:.3f} vs optimum {ek.logdet_f:.3f}")
    al = s.allocation
    t = time.perf_counter()
    mc = monte_carlo(v, f0, lim, al.monte_carlo_trials, al.monte_carlo_samples,
                     np.random.default_rng(al.seed))
    t_mc = time.perf_counter() - t
    t = time.perf_counter()
    ps = particle_swarm(v, f0, lim, al.pso_particles, al.pso_iterations,
                        np.random.default_rng(al.seed))
    t_ps = time.perf_counter() - t
    t = time.perf_counter()
    ls = local_search(v, f0, lim, alg1)
    t_ls = time.perf_counter() - t
    print(f"default grid: Alg. 1 + local search J = {ls.objective_j:.3f} in "
          f"{1e3 * t_ls:.1f} ms (after Alg. 1)")
    print(f"default grid |V| = {v.size}: greedy J = {alg1.objective_j:.3f} "
          f"(log det {alg1.logdet_f:.3f}); particle swarm J = {ps.objective_j:.3f} "
          f"in {t_ps:.2f} s [paper: 3.5 s]; Monte Carlo J = {mc.objective_j:.3f} in "
          f"{t_mc:.2f} s [paper: 20 s]; greedy / best baseline = "
          f"{alg1.objective_j / max(ps.objective_j, mc.objective_j):.4f}")


if __name__ == "__main__":
    main()
