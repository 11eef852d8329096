"""Settings: the spec's defaults, and wrong values refused with field, value and range."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gcs.planning import PlanSettings
from infoswarm.config import load_settings
from infoswarm.errors import SettingsError

EXAMPLE = Path(__file__).resolve().parents[2] / "deploy" / "plan.example.toml"


def test_defaults_are_the_specs() -> None:
    s = PlanSettings()
    assert s.sensors.camera.fx == pytest.approx(640 / math.tan(math.radians(25)))
    assert s.sensors.camera.fy == pytest.approx(360 / math.tan(math.radians(20)))
    assert (s.allocation.w_comm, s.allocation.w_sensor, s.allocation.threshold) == (
        0.18, 0.20, 0.17)
    assert (s.grid.d_min_m, s.grid.d_max_m, s.grid.el_min_deg, s.grid.el_max_deg) == (
        6.0, 14.0, -20.0, 20.0)
    assert s.comms.sinr_min_db == 10.0 and s.formation.sectors == 8
    assert s.recommended == "refined"


@pytest.mark.parametrize(
    ("overrides", "field", "words"),
    [
        (["grid.d_min_m=-1"], "grid.d_min_m", "must be > 0"),
        (["grid.el_min_deg=30", "grid.el_max_deg=10"], "grid.el_min_deg",
         "must be <= grid.el_max_deg (10.0)"),
        (["grid.d_min_m=12", "grid.d_max_m=8"], "grid.d_min_m", "must be <= grid.d_max_m"),
        (["grid.d_min_m=20", "grid.d_max_m=30"], "grid.d_min_m", "grid is empty"),
        (["grid.el_min_deg=30", "grid.el_max_deg=40"], "grid.el_min_deg..el_max_deg",
         "grid is empty"),
        (["allocation.n_max=1"], "allocation.n_max", "must be >= 2"),
        (["allocation.n_max=30"], "allocation.n_max", "must be <= formation.exact_max_uavs"),
        (["comms.activity=2"], "comms.activity", "must be <= 1"),
        (["grid.bogus=1"], "grid.bogus", "unknown setting"),
        (["recommended=best"], "recommended", "'alg1'"),
    ],
)
def test_wrong_values_name_field_value_and_range(
    overrides: list[str], field: str, words: str
) -> None:
    with pytest.raises(SettingsError) as info:
        load_settings(PlanSettings, None, overrides, section="plan")
    problems = {p.field: p for p in info.value.problems}
    assert field in problems, info.value
    assert words in problems[field].allowed
    assert field in str(info.value)


def test_example_file_loads_and_overrides_apply() -> None:
    s = load_settings(PlanSettings, EXAMPLE, ["grid.d_min_m=8"], section="plan")
    assert s.grid.d_min_m == 8.0
    assert load_settings(PlanSettings, EXAMPLE, [], section="plan") == PlanSettings()
