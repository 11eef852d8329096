"""Settings loading: a refused value names the field, the value and the allowed range."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import BaseModel, ConfigDict, Field

from infoswarm.config import load_settings
from infoswarm.errors import SettingsError


class Inner(BaseModel):
    model_config = ConfigDict(extra="forbid")
    d_min: float = Field(default=6.0, gt=0.0)
    steps: list[int] = Field(default_factory=lambda: [1, 2])


class Outer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = "x"
    inner: Inner = Field(default_factory=Inner)


def test_defaults_file_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[plan]\nname = "file"\n[plan.inner]\nd_min = 8.0\n')
    s = load_settings(Outer, path, ["inner.steps=[3, 4]"], section="plan")
    assert s.name == "file"
    assert s.inner.d_min == 8.0
    assert s.inner.steps == [3, 4]


def test_error_names_field_value_and_range() -> None:
    with pytest.raises(SettingsError) as info:
        load_settings(Outer, None, ["inner.d_min=-1"])
    (problem,) = info.value.problems
    assert problem.field == "inner.d_min"
    assert problem.value == -1
    assert problem.allowed == "must be > 0.0"
    assert "inner.d_min = -1: must be > 0.0" in str(info.value)


def test_unknown_key_and_bad_override() -> None:
    with pytest.raises(SettingsError, match=r"inner\.dmin = 3: unknown setting"):
        load_settings(Outer, None, ["inner.dmin=3"])
    with pytest.raises(SettingsError, match="expected KEY=VALUE"):
        load_settings(Outer, None, ["inner.d_min"])


def test_missing_and_malformed_file(tmp_path: Path) -> None:
    with pytest.raises(SettingsError, match="file not found"):
        load_settings(Outer, tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(SettingsError, match="not TOML"):
        load_settings(Outer, bad)
