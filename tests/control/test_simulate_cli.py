"""``infoswarm simulate`` as an operator runs it: table, PNGs, metrics JSON, bad settings."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from infoswarm.cli import main

FIXTURE = Path(__file__).parent / "data" / "plan_6uav.json"


def test_simulate_prints_the_table_and_writes_figures_and_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ["simulate", "--plan", str(FIXTURE), "--controller", "all", "--out", str(tmp_path),
         "--set", "scenario.duration_s=40"]
    )  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert "Performance of different flight control" in out
    for number in ("437.7", "1043.5", "2858.8"):  # the paper's E_total beside ours
        assert number in out
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert set(report["runs"]) == {
        f"{p}/{law}" for p in ("default", "paper") for law in ("log", "quadratic", "apf")
    }
    default_log = report["runs"]["default/log"]["metrics"]
    assert default_log["final_position_error_m"] <= 0.05
    assert f"{default_log['e_total']:.1f}" in out
    assert report["runs"]["paper/log"]["control"]["length_scale_m"] == 1.0
    for name in ("trajectories", "errors"):
        png = tmp_path / f"{name}_default_apf.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_setting_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        ["simulate", "--plan", str(FIXTURE), "--out", str(tmp_path), "--no-figures",
         "--set", "control.k1=-1"]
    )  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "control.k1" in err and "> 0" in err


def test_config_file_and_overrides_layer_on_the_preset(tmp_path: Path) -> None:
    from sim_bridge.simulate_cli import load

    cfg = tmp_path / "sim.toml"
    cfg.write_text("[control]\nk2 = 2.0\nv_max_mps = 4.0\n[scenario]\nduration_s = 10\n")
    s = load("paper", cfg, ["control.v_max_mps=3.5"])
    assert s.control.length_scale_m == 1.0  # from the preset
    assert s.control.k2 == 2.0  # from the file
    assert s.control.v_max_mps == 3.5  # --set wins
    assert s.scenario.duration_s == 10


def test_cli_choices_match_the_controller() -> None:
    from companion.control import PRESETS, Law
    from sim_bridge.simulate_cli import LAWS, PRESET_NAMES

    assert set(LAWS) == {law.value for law in Law}
    assert set(PRESET_NAMES) == set(PRESETS)


def test_unusable_plan_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "plan.json"
    bad.write_text('{"slots": []}')
    assert main(["simulate", "--plan", str(bad), "--out", str(tmp_path)]) == 2
    assert "--plan" in capsys.readouterr().err
    assert main(["simulate", "--plan", str(tmp_path / "missing.json")]) == 2
