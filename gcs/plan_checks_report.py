"""The plan report's checks: Gamma on two measures, the Monte Carlo of log det F, and the
paper's remaining planning figures, as tables (Markdown and console) and pictures
(matplotlib Agg). :mod:`gcs.planning` computes; this module writes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from gcs.planning.checks import HEMI, ScanReport, settings_label
from gcs.planning.coverage import (
    Directions,
    continuous_gamma,
    fine_directions,
    gamma,
    paper_directions,
    sensor_fov,
)
from gcs.planning.montecarlo import ScanFigures
from gcs.planning.paper_figures import PAPER, PaperFigures
from gcs.planning.planner import VARIANTS, PlanningResult

Rows = list[tuple[str, ...]]
LABELS = {
    "alg1": "Alg. 1", "alg2_sector": "Alg. 2 (sector)", "alg2_exact": "Alg. 2 (exact)",
    "ground": "Alg. 2 (ground)", "uniform": "uniform enclosure",
    "refined": "refined (beyond paper)", "camera_only": "Alg. 1, camera only",
    "lidar_only": "Alg. 1, LiDAR only",
}


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


def _label(name: str) -> str:
    return LABELS.get(name, name)


# --- Gamma on two measures ----------------------------------------------------------------

GAMMA_COLUMNS = ("formation", "Gamma N=36 (paper)", "Gamma N=360", "Gamma N_fine",
                 "continuous limit", "360 vs N_fine")


def gamma_rows(result: PlanningResult) -> Rows:
    s = result.settings
    cov = s.coverage
    rows: Rows = []
    for name in VARIANTS:
        f = result.formations[name]
        hfov, reach = sensor_fov(f.sensor, s)
        g36 = float(gamma(f.r, hfov, reach, cov, paper_directions(cov)))
        g360 = float(gamma(f.r, hfov, reach, cov, Directions(360, centred=True)))
        gf = float(gamma(f.r, hfov, reach, cov, fine_directions(cov)))
        gc = continuous_gamma(f.r, hfov, reach, cov)
        mark = " *" if name == result.plan.variant else ""
        rows.append((_label(name) + mark, _f(g36), _f(g360, 4), _f(gf, 4), _f(gc, 4),
                     f"{100 * (g360 - gf) / gf:+.3f}%"))
    return rows


def refinement_verdict(result: PlanningResult) -> str:
    """What is left of the refinement's gain over the uniform enclosure."""
    f = result.figures
    ref, uni = f["refined"], f["uniform"]
    same = bool(np.allclose(result.formations["refined"].r, result.formations["uniform"].r))
    paper_gain = 100 * (ref.gamma - uni.gamma) / uni.gamma
    fine_gain = 100 * (ref.gamma_fine - uni.gamma_fine) / uni.gamma_fine
    head = (f"Refinement vs uniform enclosure: Gamma {ref.gamma:.3f} vs {uni.gamma:.3f} on the "
            f"paper's 36 directions ({paper_gain:+.1f}%), {ref.gamma_fine:.4f} vs "
            f"{uni.gamma_fine:.4f} on {result.settings.coverage.fine_directions} "
            f"({fine_gain:+.2f}%); minimum SINR {ref.sinr_min_db:.2f} vs {uni.sinr_min_db:.2f} "
            "dB. ")
    # the artefact, measured: the uniform enclosure turned in steps of the refinement pool's
    # azimuth step over one spacing, on the paper's directions and on the fine ones
    s, uniform = result.settings, result.formations["uniform"]
    hfov, reach = sensor_fov(uniform.sensor, s)
    step = s.formation.refine_az_step_deg
    turns = np.arange(0.0, 360.0 / uniform.r.shape[0], step)
    g36, gfine = [], []
    for deg in turns:
        c, sn = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        r = uniform.r @ np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
        g36.append(float(gamma(r, hfov, reach, s.coverage, paper_directions(s.coverage))))
        gfine.append(float(gamma(r, hfov, reach, s.coverage, fine_directions(s.coverage))))
    k = int(np.argmax(g36))
    artefact = (f"The uniform enclosure turned by {turns[k]:g} deg has Gamma {g36[k]:.3f} on the "
                f"paper's directions ({100 * (g36[k] - g36[0]) / g36[0]:+.1f}%: field-of-view "
                f"edges landing on them) and {gfine[k]:.4f} on the fine ones "
                f"({100 * (gfine[k] - gfine[0]) / gfine[0]:+.3f}%).")
    if same:
        return head + ("Nothing is left: no formation found beats the uniform enclosure on the "
                       "fine Gamma or the minimum SINR, so the refined plan IS the uniform "
                       "enclosure. " + artefact)
    return head + "The gain on the fine measure is what is left. " + artefact


# --- the Monte Carlo ------------------------------------------------------------------------

SCAN_COLUMNS = ("formation", "sensors", "log det F", "-log det F (CRB)", "empirical log det",
                "sqrt(tr F^-1) mm", "RMSE mm", "RMSE / CRB", "unconverged")


def _scan_row(r: ScanFigures, label: str) -> tuple[str, ...]:
    return (label, r.sensors, _f(r.logdet_f), _f(r.crb_logdet),
            f"{r.empirical_logdet:.3f} +- {r.empirical_logdet_se:.3f}",
            _f(1e3 * r.crb_rmse_m, 3), f"{1e3 * r.rmse_m:.3f} +- {1e3 * r.rmse_se_m:.3f}",
            _f(r.rmse_ratio, 3), str(r.unconverged))


def scan_rows(rep: ScanReport, planned: str) -> Rows:
    """The named formations, then a summary row of the hemispherical draws."""
    rows = [_scan_row(r, _label(r.name) + (" *" if r.name == planned else ""))
            for r in rep.rows if not r.name.startswith(HEMI)]
    d = rep.draws
    if d:
        ratio = np.array([r.rmse_ratio for r in d])
        rows.append((f"hemispherical ({len(d)} draws)", d[0].sensors,
                     f"{np.mean([r.logdet_f for r in d]):.3f} (mean)",
                     f"{np.mean([r.crb_logdet for r in d]):.3f}",
                     f"{np.mean([r.empirical_logdet for r in d]):.3f} (mean)",
                     f"{1e3 * np.mean([r.crb_rmse_m for r in d]):.3f}",
                     f"{1e3 * np.mean([r.rmse_m for r in d]):.3f} (mean)",
                     f"{ratio.min():.3f}..{ratio.max():.3f}",
                     str(sum(r.unconverged for r in d))))
    return rows


def draw_rows(rep: ScanReport) -> Rows:
    return [_scan_row(r, r.name) for r in rep.draws]


def scan_lines(rep: ScanReport, result: PlanningResult) -> list[str]:
    """The verdicts: the 10% target, the ranking, the paper's claim, the robustness."""
    rk, cl = rep.ranking, rep.claim
    ratio = np.array([r.rmse_ratio for r in rep.rows])
    worst = rep.rows[int(np.argmax(np.abs(ratio - 1)))]
    out = [
        f"Setup: {settings_label(result.settings)}; the truth at the target, each scan's "
        "prior mean drawn from the prior; Gauss-Newton MAP from it (a second start from the "
        "measurements' own fix where that fails). RMSE errors are bootstrap standard errors.",
        f"RMSE within 10% of sqrt(trace F^-1): {int(np.sum(np.abs(ratio - 1) <= 0.10))} of "
        f"{ratio.size} formations (ratio {ratio.min():.3f}..{ratio.max():.3f}; the farthest: "
        f"{_label(worst.name)} at {worst.rmse_ratio:.3f}). Unconverged scans: "
        f"{sum(r.unconverged for r in rep.rows)}.",
        f"Ranking by log det F against the empirical log det over {len(rep.rows)} formations: "
        f"Spearman {rk.spearman_logdet:.4f}, Kendall tau-b {rk.kendall_logdet:.4f}; "
        f"{rk.discordant} of {rk.pairs} pairs ordered the other way, {rk.discordant_resolved} "
        "of them by more than 2 combined standard errors (at 2 sigma about 5% of the "
        "discordant pairs would be by chance): the disagreements are ties within Monte Carlo "
        "noise.",
        f"Against the empirical RMSE: Spearman {rk.spearman_rmse:.4f}, Kendall "
        f"{rk.kendall_rmse:.4f}; {rk.discordant_rmse} pairs discordant, "
        f"{rk.discordant_rmse_resolved} resolved: log det F (D-optimality, the volume of the "
        "error ellipsoid) does not order trace F^-1 (A-optimality, the RMSE) exactly, and "
        "these pairs are that difference, not noise.",
        f"The paper's task-level claim (Gazebo: up to 20.2% better perception than 100 "
        f"hemispherical formations), our analogue: the planned formation "
        f"({_label(cl.planned)}) achieves RMSE {1e3 * cl.planned_rmse_m:.3f} +- "
        f"{1e3 * cl.planned_rmse_se_m:.3f} mm against the {cl.draws} hemispherical draws' "
        f"mean {1e3 * cl.mean_rmse_m:.3f} mm ({cl.improvement(cl.mean_rmse_m):.1f}% better), "
        f"median {1e3 * cl.median_rmse_m:.3f} mm ({cl.improvement(cl.median_rmse_m):.1f}%), "
        f"best {1e3 * cl.best_rmse_m:.3f} mm ({cl.improvement(cl.best_rmse_m):.1f}%); better "
        f"than {cl.better_than} of {cl.draws}.",
    ]
    for x in rep.robustness:
        out.append(
            f"Robustness, {x.change}: RMSE moved by at most {x.max_rmse_shift_sigma:.2f} "
            f"combined standard errors ({100 * x.within_2_sigma:.0f}% of formations within 2; "
            f"the largest of {len(rep.rows)} independent normal shifts is typically about "
            f"{_max_normal(len(rep.rows)):.1f}), empirical log det by at most "
            f"{x.max_logdet_shift_sigma:.2f}; Spearman {x.spearman_logdet:.4f}; "
            f"improvement over the draws' mean {x.improvement_mean_pct:.1f}%.")
    return out


def _max_normal(n: int) -> float:
    """Median of the largest of n half-normal |Z|: the quantile 0.5^(1/n) of |Z|."""
    from statistics import NormalDist
    return NormalDist().inv_cdf(0.5 + 0.5 * 0.5 ** (1 / n))


def scan_json(rep: ScanReport) -> dict[str, Any]:
    return {
        "formations": [{
            "name": r.name, "sensors": r.sensors, "logdet_f": r.logdet_f,
            "crb_logdet": r.crb_logdet, "empirical_logdet": r.empirical_logdet,
            "empirical_logdet_se": r.empirical_logdet_se, "crb_rmse_m": r.crb_rmse_m,
            "rmse_m": r.rmse_m, "rmse_se_m": r.rmse_se_m, "scans": r.scans,
            "unconverged": r.unconverged, "iterations_mean": r.iterations_mean}
            for r in rep.rows],
        "ranking": vars(rep.ranking),
        "claim": {**vars(rep.claim),
                  "improvement_vs_mean_pct": rep.claim.improvement(rep.claim.mean_rmse_m),
                  "improvement_vs_median_pct": rep.claim.improvement(rep.claim.median_rmse_m),
                  "improvement_vs_best_pct": rep.claim.improvement(rep.claim.best_rmse_m)},
        "robustness": [vars(x) for x in rep.robustness],
    }


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig: Any, path: Path) -> str:
    """Lay the figure out, write it, close it; its file name."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path.name


def draw_scans(rep: ScanReport, planned: str, out: Path) -> list[str]:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5))
    crb = np.array([1e3 * r.crb_rmse_m for r in rep.rows])
    emp = np.array([1e3 * r.rmse_m for r in rep.rows])
    se = np.array([1e3 * r.rmse_se_m for r in rep.rows])
    hemi = np.array([r.name.startswith(HEMI) for r in rep.rows])
    lo, hi = 0.9 * crb.min(), 1.1 * crb.max()
    line = np.linspace(lo, hi, 2)
    a.fill_between(line, 0.9 * line, 1.1 * line, color="0.9", label="+-10% of the bound")
    a.plot(line, line, color="0.5", lw=1, label="RMSE = sqrt(trace F^-1)")
    a.errorbar(crb[hemi], emp[hemi], yerr=se[hemi], fmt="o", ms=3, color="tab:gray",
               alpha=0.7, label="hemispherical draws")
    a.errorbar(crb[~hemi], emp[~hemi], yerr=se[~hemi], fmt="o", ms=6, color="tab:blue",
               label="report's formations")
    for r, x, y in zip(rep.rows, crb, emp, strict=True):
        if r.name in (planned, "camera_only", "lidar_only"):  # the rest sit on the planned
            a.annotate(_label(r.name), (x, y), fontsize=7, xytext=(4, -8),
                       textcoords="offset points")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("sqrt(trace F^-1), mm (Cramer-Rao bound)")
    a.set_ylabel("empirical RMSE, mm (Monte Carlo, single scan)")
    a.set_title("Achieved error against the bound", fontsize=10)
    a.legend(fontsize=7, loc="upper left")
    d = np.array([1e3 * r.rmse_m for r in rep.draws])
    b.hist(d, bins=20, color="tab:gray", alpha=0.8, label=f"{d.size} hemispherical draws")
    cl = rep.claim
    for x, name, colour in ((1e3 * cl.mean_rmse_m, "mean", "tab:orange"),
                            (1e3 * cl.median_rmse_m, "median", "tab:green"),
                            (1e3 * cl.best_rmse_m, "best", "tab:purple"),
                            (1e3 * cl.planned_rmse_m, f"planned ({_label(planned)})",
                             "tab:red")):
        b.axvline(x, color=colour, lw=2, label=f"{name}: {x:.2f} mm")
    b.set_xlabel("empirical RMSE, mm")
    b.set_ylabel("draws")
    b.set_title(f"Planned formation {cl.improvement(cl.mean_rmse_m):.1f}% below the draws' "
                "mean", fontsize=10)
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "montecarlo.png", dpi=110)
    plt.close(fig)
    return ["montecarlo.png"]


# --- the paper's remaining figures ------------------------------------------------------

PaperTable = tuple[str, tuple[str, ...], Rows, str]


def paper_tables(p: PaperFigures) -> list[PaperTable]:
    """(title, columns, rows, the paper's reading) of each figure."""
    cv = p.convergence
    conv: Rows = [(str(k + 1), cv.sensors[k], _f(cv.logdet_f[k + 1]), _f(cv.gains[k]),
             "kept" if k < cv.stop else ("stop: G <= rho" if k == cv.stop else "past stop"))
            for k in range(len(cv.gains))]
    el_steps = sorted({c.el_step_deg for c in p.discretisation}, reverse=True)
    disc: Rows = []
    for az in sorted({c.az_step_deg for c in p.discretisation}, reverse=True):
        cells = {c.el_step_deg: c for c in p.discretisation if c.az_step_deg == az}
        disc.append((f"{az:g}", *(f"{cells[e].logdet_f:.4f} {cells[e].sensors}"
                                   for e in el_steps)))
    noise: Rows = [(f"{n.factor:.1f}x", _f(n.fixed_logdet_f), _f(n.reoptimised_logdet_f),
              _f(n.fixed_logdet_f - n.reoptimised_logdet_f, 6), n.reoptimised_sensors,
              "yes" if n.same_allocation else "NO") for n in p.noise]
    rt: Rows = [(str(r.candidates), r.method, _f(1e3 * r.seconds, 1), _f(r.logdet_f),
           _f(r.objective_j), r.sensors) for r in p.run_times]
    drop = p.noise[0].fixed_logdet_f - p.noise[-1].fixed_logdet_f
    k = p.noise[-1].factor
    return [
        ("Greedy convergence (paper Fig. Q1_curves)",
         ("UAVs", "pick", "log det F", "net gain G", "Alg. 1"), conv, PAPER["convergence"]),
        ("Angular discretisation: log det F of Alg. 1 (rows: azimuth step deg; columns: "
         "elevation step deg)", ("az step", *tuple(f"el {e:g}" for e in el_steps)), disc,
         PAPER["discretisation"]),
        ("Noise inflation (Q scaled): Test A fixed at 1.0x, Test B re-optimised",
         ("Q factor", "Test A log det F", "Test B log det F", "A - B", "Test B sensors",
          "same allocation"), noise,
         PAPER["noise"] + f". Ours: a drop of {drop:.2f} from 1.0x to {k:.1f}x, "
         f"3 ln {k:g} = {3 * math.log(k):.2f} when the prior is negligible; the paper's drop "
         f"of 4.16 is 3 ln 4, i.e. its 2.0x scaled the standard deviations, not the "
         "covariances"),
        ("Run time against |V| (benchmark grids, d = 10 m)",
         ("|V|", "method", "time ms", "log det F", "J", "sensors"), rt, PAPER["run_time"]),
    ]


def draw_paper(p: PaperFigures, out: Path) -> list[str]:
    plt = _plt()
    names = []
    cv = p.convergence
    fig, (a, b) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    k = np.arange(len(cv.logdet_f))
    a.plot(k, cv.logdet_f, "o-")
    a.axvline(cv.stop, color="tab:red", ls="--", label=f"Alg. 1 stops ({cv.stop} UAVs)")
    a.set_ylabel("log det F")
    a.legend(fontsize=8)
    b.bar(k[1:], cv.gains, color=["tab:green" if s == "lidar" else "tab:blue"
                                  for s in cv.sensors])
    b.axhline(cv.threshold, color="tab:red", ls="--", label=f"rho = {cv.threshold}")
    b.set_yscale("symlog", linthresh=0.1)
    b.set_xlabel("UAVs")
    b.set_ylabel("net marginal gain G")
    b.legend(fontsize=8)
    fig.suptitle("Greedy convergence (green: LiDAR, blue: camera)", fontsize=10)
    names.append(_save(fig, out / "paper_convergence.png"))

    az = sorted({c.az_step_deg for c in p.discretisation}, reverse=True)
    el = sorted({c.el_step_deg for c in p.discretisation}, reverse=True)
    grid = np.array([[next(c.logdet_f for c in p.discretisation
                           if c.az_step_deg == x and c.el_step_deg == y) for y in el]
                     for x in az])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(grid, cmap="viridis")
    ax.set_xticks(range(len(el)), [f"{e:g}" for e in el])
    ax.set_yticks(range(len(az)), [f"{a_:g}" for a_ in az])
    for i in range(len(az)):
        for j in range(len(el)):
            ax.text(j, i, f"{grid[i, j]:.3f}", ha="center", va="center", fontsize=7,
                    color="w")
    ax.set_xlabel("elevation step, deg")
    ax.set_ylabel("azimuth step, deg")
    fig.colorbar(im, label="log det F of Alg. 1")
    ax.set_title("Angular discretisation", fontsize=10)
    names.append(_save(fig, out / "paper_discretisation.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    f = [n.factor for n in p.noise]
    ax.plot(f, [n.fixed_logdet_f for n in p.noise], "o-", label="Test A: fixed at 1.0x")
    ax.plot(f, [n.reoptimised_logdet_f for n in p.noise], "x--", ms=9,
            label="Test B: re-optimised")
    ax.set_xlabel("noise inflation (Q scaled)")
    ax.set_ylabel("log det F")
    ax.legend(fontsize=8)
    ax.set_title("Noise inflation", fontsize=10)
    names.append(_save(fig, out / "paper_noise.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    for method in dict.fromkeys(r.method for r in p.run_times):
        rs = [r for r in p.run_times if r.method == method]
        ax.plot([r.candidates for r in rs], [1e3 * r.seconds for r in rs], "o-", label=method)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("|V| candidates")
    ax.set_ylabel("run time, ms")
    ax.legend(fontsize=8)
    ax.set_title("Run time against the grid", fontsize=10)
    names.append(_save(fig, out / "paper_run_time.png"))
    return names


def paper_json(p: PaperFigures) -> dict[str, Any]:
    return {"convergence": vars(p.convergence),
            "discretisation": [vars(c) for c in p.discretisation],
            "noise": [vars(n) for n in p.noise], "run_times": [vars(r) for r in p.run_times],
            "paper": PAPER}
