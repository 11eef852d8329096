"""``infoswarm plan`` writes what it says and prints both tables."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from infoswarm.cli import main
from infoswarm.domain.plan import Plan

QUICK = ["--set", "allocation.monte_carlo_samples=5", "--set", "allocation.pso_iterations=3",
         "--set", "comms.fading_draws=50", "--set", "formation.hemispherical_draws=10",
         "--set", "scan_check.scans=200", "--set", "scan_check.bootstrap=50"]


def test_plan_writes_plan_report_and_pictures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["plan", "--out", str(out), *QUICK]) == 0
    printed = capsys.readouterr().out
    assert "Performance of different formations" in printed
    assert "UAV-sensor allocation against baselines" in printed
    for label in ("Alg. 2 (sector)", "Alg. 2 (exact)", "uniform enclosure",
                  "hemispherical (mean)", "refined", "exhaustive", "particle swarm"):
        assert label in printed
    plan = Plan.load(out / "plan.json")
    assert plan.variant == "refined"
    report = json.loads((out / "report.json").read_text())
    assert report["recommended"] == "refined"
    assert set(report["formations"]) >= {"alg1", "alg2_sector", "alg2_exact", "ground",
                                         "uniform", "refined", "hemispherical"}
    assert report["formations"]["refined"]["logdet_f"] == pytest.approx(plan.figures.logdet_f)
    md = (out / "report.md").read_text()
    assert "| Alg. 2 (exact) |" in md and "coverage_rose.png" in md
    for name in ("alg1", "alg2_sector", "alg2_exact", "ground", "uniform", "refined"):
        png = out / f"formation_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert Plan.load(out / "plans" / f"{name}.json").variant == name
    assert (out / "coverage_rose.png").stat().st_size > 1000
    # the Monte Carlo check, on by default: every formation, in the console and the report
    assert "Monte Carlo: does log det F mean what it claims?" in printed
    assert "Gamma on the paper's 36 directions and on N_fine = 3600" in printed
    names = {r["name"] for r in report["monte_carlo"]["formations"]}
    assert names >= {"alg1", "alg2_sector", "alg2_exact", "ground", "uniform", "refined",
                     "camera_only", "lidar_only"}
    assert sum(n.startswith("hemispherical_") for n in names) == 10
    assert "### Monte Carlo: every hemispherical draw" in md
    assert (out / "montecarlo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_paper_figures_and_robustness(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    quick = [*QUICK, "--set", "allocation.monte_carlo_trials=2"]
    assert main(["plan", "--out", str(tmp_path), "--paper-figures", "--robustness",
                 *quick]) == 0
    printed = capsys.readouterr().out
    for title in ("Greedy convergence", "Angular discretisation", "Noise inflation",
                  "Run time against |V|", "Robustness, seed 0 -> 1", "Robustness, scans"):
        assert title in printed
    report = json.loads((tmp_path / "report.json").read_text())
    assert len(report["monte_carlo"]["robustness"]) == 3
    assert report["paper_figures"]["noise"][0]["same_allocation"] is True
    for png in ("paper_convergence.png", "paper_discretisation.png", "paper_noise.png",
                "paper_run_time.png"):
        assert (tmp_path / png).stat().st_size > 1000


def test_plan_ground_flag_recommends_a_ground_plan(tmp_path: Path) -> None:
    assert main(["plan", "--ground", "--out", str(tmp_path), *QUICK]) == 0
    plan = Plan.load(tmp_path / "plan.json")
    assert plan.ground and min(s.offset[2] for s in plan.slots) >= -1e-9


def test_plan_refuses_a_bad_setting(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["plan", "--out", str(tmp_path), "--set", "grid.el_min_deg=30"])
    err = capsys.readouterr().err
    assert code == 2
    assert "grid.el_min_deg = 30" in err and "must be <= grid.el_max_deg" in err
    assert not (tmp_path / "plan.json").exists()


def test_plan_says_why_it_cannot_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["plan", "--out", str(tmp_path), "--set", "allocation.threshold=100"])
    assert code == 2
    assert "a formation needs at least 2" in capsys.readouterr().err
    assert not (tmp_path / "plan.json").exists()
