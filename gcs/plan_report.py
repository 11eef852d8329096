"""The plan report: the two tables, JSON and Markdown, and the pictures (matplotlib Agg).

Table 1 has the form of the paper's "Performance of different formations"; table 2 compares
Alg. 1 with single-modality allocations and with search baselines, with run times. This is
the I/O side of planning: :mod:`gcs.planning` computes, this module writes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.planning.checks import ScanReport
from gcs.planning.compare import AllocationRow
from gcs.planning.coverage import directions
from gcs.planning.figures import FormationFigures
from gcs.planning.paper_figures import PaperFigures
from gcs.planning.planner import PlanningResult
from infoswarm.domain.plan import Plan, Sensor

FORMATION_LABELS = {
    "alg1": "Alg. 1",
    "alg2_sector": "Alg. 2 (sector)",
    "alg2_exact": "Alg. 2 (exact)",
    "ground": "Alg. 2 (ground)",
    "uniform": "uniform enclosure",
    "hemispherical": "hemispherical (mean)",
    "refined": "refined (beyond paper)",
}
FORMATION_COLUMNS = ("formation", "sensors", "log det F", "J", "Gamma (N=36)",
                     "Gamma (N_fine)", "SINR mean dB",
                     "SINR min dB", "floor met", "fading mean/min dB", "outage")
ALLOCATION_COLUMNS = ("method", "grid", "candidates", "sensors", "log det F", "J", "time ms",
                      "note")

# The paper's Tab. "Performance of different formations" (its units; not comparable in
# absolute value: see docs/planning.md).
PAPER_FORMATIONS = {
    "alg1": (16.48, 0.61, 6.97, 1.78),
    "alg2_sector": (16.48, 0.76, 14.23, 11.51),
    "ground": (16.41, 0.76, 13.78, 11.02),
    "uniform": (16.12, 0.74, 14.92, 12.89),
}


@dataclass(frozen=True)
class Table:
    title: str
    columns: tuple[str, ...]
    rows: Sequence[tuple[str, ...]]


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


def formation_table(result: PlanningResult) -> Table:
    rows = []
    for key, label in FORMATION_LABELS.items():
        fig = result.figures.get(key)
        if fig is None:
            continue
        mark = " *" if key == result.plan.variant else ""
        rows.append((label + mark, fig.sensors, _f(fig.logdet_f), _f(fig.objective_j),
                     _f(fig.gamma), _f(fig.gamma_fine, 4), _f(fig.sinr_mean_db, 2),
                     _f(fig.sinr_min_db, 2),
                     "yes" if fig.floor_met else "NO",
                     f"{fig.fading.mean_db:.2f}/{fig.fading.min_db:.2f}",
                     f"{100 * fig.fading.outage:.1f}%"))
    return Table("Performance of different formations (* recommended)", FORMATION_COLUMNS,
                 rows)


def allocation_table(rows: list[AllocationRow]) -> Table:
    out = [(r.method, r.grid, str(r.candidates), r.sensors, _f(r.logdet_f), _f(r.objective_j),
            _f(1000 * r.seconds, 1), r.note) for r in rows]
    return Table("UAV-sensor allocation against baselines (same objective J)",
                 ALLOCATION_COLUMNS, out)


def _figures_json(fig: FormationFigures) -> dict[str, Any]:
    return {"sensors": fig.sensors, "n_camera": fig.n_camera, "n_lidar": fig.n_lidar,
            "logdet_f": fig.logdet_f, "objective_j": fig.objective_j, "gamma": fig.gamma,
            "gamma_fine": fig.gamma_fine,
            "sinr_mean_db": fig.sinr_mean_db, "sinr_min_db": fig.sinr_min_db,
            "sinr_floor_met": fig.floor_met, "fading_mean_db": fig.fading.mean_db,
            "fading_min_db": fig.fading.min_db, "fading_outage": fig.fading.outage,
            "coverage_per_direction": list(fig.phi)}


def report_json(result: PlanningResult, rows: list[AllocationRow]) -> dict[str, Any]:
    def num(x: float) -> float | None:
        return x if math.isfinite(x) else None
    return {
        "recommended": result.plan.variant,
        "settings": result.settings.model_dump(mode="json"),
        "formations": {k: _figures_json(v) for k, v in result.figures.items()},
        "plans": {k: p.plan_id for k, p in result.variants.items()},
        "allocations": [
            {"method": r.method, "grid": r.grid, "candidates": r.candidates,
             "sensors": r.sensors, "logdet_f": num(r.logdet_f), "objective_j": num(r.objective_j),
             "seconds": r.seconds, "note": r.note} for r in rows],
        "paper_formations": {k: dict(zip(("logdet_f", "gamma", "sinr_mean_db", "sinr_min_db"),
                                         v, strict=True))
                             for k, v in PAPER_FORMATIONS.items()},
        "notes": list(result.notes),
    }


def table_lines(t: Table, level: str = "##") -> list[str]:
    lines = [f"{level} {t.title}", "", "| " + " | ".join(t.columns) + " |",
             "|" + "---|" * len(t.columns)]
    return lines + ["| " + " | ".join(r) + " |" for r in t.rows] + [""]


def markdown(tables: list[Table], notes: tuple[str, ...], pictures: list[str],
             extra: list[str] | None = None) -> str:
    lines = ["# Plan report", ""]
    for t in tables:
        lines += table_lines(t)
    lines += extra or []
    lines += ["## Paper's figures (its units)", "",
              "| formation | log det F | Gamma | SINR mean dB | SINR min dB |",
              "|---|---|---|---|---|"]
    lines += [f"| {FORMATION_LABELS[k]} | " + " | ".join(str(x) for x in v) + " |"
              for k, v in PAPER_FORMATIONS.items()]
    lines += ["", "## Notes", ""] + [f"- {n}" for n in notes] + ["", "## Pictures", ""]
    lines += [f"![{p}]({p})" for p in pictures]
    return "\n".join(lines) + "\n"


def draw_formation(plan: Plan, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    off = plan.offsets()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for i, j in plan.edges:
        ax.plot(*zip(off[i], off[j], strict=True), color="0.7", lw=1)
    for sensor, marker, colour in ((Sensor.CAMERA, "o", "tab:blue"),
                                   (Sensor.LIDAR, "^", "tab:green")):
        sel = [s.index for s in plan.slots if s.sensor is sensor]
        if sel:
            ax.scatter(off[sel, 0], off[sel, 1], off[sel, 2], marker=marker, s=60, c=colour,
                       label=f"{sensor.value} ({len(sel)})", depthshade=False)
    for s in plan.slots:
        ax.text(*off[s.index], f" {s.index}" + (" leader" if s.index == plan.leader else ""))
    ax.scatter([0], [0], [0], marker="*", s=200, c="tab:red", label="target")
    ax.set_xlabel("east m")
    ax.set_ylabel("north m")
    ax.set_zlabel("up m")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_coverage_rose(result: PlanningResult, path: Path,
                       keys: tuple[str, ...] = ("alg1", "alg2_exact", "uniform", "refined")
                       ) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = result.settings.coverage.directions
    theta = directions(n)
    fig, axes = plt.subplots(1, len(keys), subplot_kw={"projection": "polar"},
                             figsize=(4 * len(keys), 4))
    for ax, key in zip(np.atleast_1d(axes), keys, strict=True):
        phi = np.array(result.figures[key].phi)
        blind = phi <= 0
        ax.bar(theta[~blind], phi[~blind], width=2 * np.pi / n * 0.9, color="tab:blue")
        ax.bar(theta[blind], np.full(blind.sum(), 0.08 * max(phi.max(), 1e-9)),
               width=2 * np.pi / n * 0.9, color="tab:red", label="blind spot")
        ax.set_title(f"{FORMATION_LABELS[key]}\nGamma = {result.figures[key].gamma:.3f}", pad=14,
                     fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_sections(result: PlanningResult, scans: ScanReport | None,
                   paper: PaperFigures | None) -> tuple[list[Table], list[str]]:
    """The checks' tables and Markdown (Gamma on two measures always; the Monte Carlo and
    the paper's figures when computed)."""
    from gcs import plan_checks_report as cr

    n_fine = result.settings.coverage.fine_directions
    tables = [Table(f"Gamma on the paper's 36 directions and on N_fine = {n_fine} (what Alg. 2, "
                    "the refinement and the recommendation use)", cr.GAMMA_COLUMNS,
                    cr.gamma_rows(result))]
    lines = [*table_lines(tables[0]), cr.refinement_verdict(result), ""]
    if scans is not None:
        t = Table("Monte Carlo: does log det F mean what it claims? (single scans, * planned)",
                  cr.SCAN_COLUMNS, cr.scan_rows(scans, result.plan.variant))
        tables.append(t)
        lines += table_lines(t) + [f"- {x}" for x in cr.scan_lines(scans, result)] + [""]
        lines += table_lines(Table("Monte Carlo: every hemispherical draw", cr.SCAN_COLUMNS,
                                   cr.draw_rows(scans)), "###")
    if paper is not None:
        lines += ["## The paper's remaining planning figures", ""]
        for title, cols, rows, reading in cr.paper_tables(paper):
            t = Table(title, cols, rows)
            tables.append(t)
            lines += [*table_lines(t, "###"), f"Paper: {reading}.", ""]
    return tables, lines


def write_report(result: PlanningResult, rows: list[AllocationRow], out: Path,
                 scans: ScanReport | None = None,
                 paper: PaperFigures | None = None) -> list[Path]:
    """Write plan.json, plans/<variant>.json, report.json, report.md and the PNGs.

    ``scans`` (:func:`gcs.planning.checks.scan_report`) and ``paper``
    (:func:`gcs.planning.paper_figures.paper_figures`) add their sections and pictures;
    without them (the demo's report) the report stays as fast as the planner."""
    from gcs import plan_checks_report as cr

    out.mkdir(parents=True, exist_ok=True)
    written = [out / "plan.json"]
    result.plan.save(written[0])
    (out / "plans").mkdir(exist_ok=True)
    for name, plan in result.variants.items():
        plan.save(out / "plans" / f"{name}.json")
        written.append(out / "plans" / f"{name}.json")
    pictures = []
    for name, plan in result.variants.items():
        png = f"formation_{name}.png"
        draw_formation(plan, out / png, FORMATION_LABELS[name])
        pictures.append(png)
    draw_coverage_rose(result, out / "coverage_rose.png")
    pictures.append("coverage_rose.png")
    if scans is not None:
        pictures += cr.draw_scans(scans, result.plan.variant, out)
    if paper is not None:
        pictures += cr.draw_paper(paper, out)
    tables = [formation_table(result), allocation_table(rows)]
    _, extra = check_sections(result, scans, paper)
    body = report_json(result, rows)
    if scans is not None:
        body["monte_carlo"] = cr.scan_json(scans)
    if paper is not None:
        body["paper_figures"] = cr.paper_json(paper)
    (out / "report.json").write_text(json.dumps(body, indent=2, default=_json_default) + "\n",
                                     encoding="utf-8")
    (out / "report.md").write_text(markdown(tables, result.notes, pictures, extra),
                                   encoding="utf-8")
    written += [out / "report.json", out / "report.md"] + [out / p for p in pictures]
    return written


def _json_default(x: object) -> object:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, tuple | list):
        return list(x)
    raise TypeError(f"not JSON: {type(x).__name__}")
