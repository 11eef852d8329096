"""Control settings: the spec's defaults, the paper preset, refused values, the public face."""

from __future__ import annotations

import pytest

import companion.control as control
from companion.control import ControlParams, ControlSettings, Damping, preset
from infoswarm.config import load_settings
from infoswarm.errors import SettingsError


def test_defaults_are_the_specs() -> None:
    s = ControlSettings()
    assert (s.k1, s.k2, s.kp, s.length_scale_m) == (4.0, 1.5, 10.0, 3.0)
    assert (s.v_max_mps, s.a_max_mps2, s.d_sep_m, s.rate_hz) == (5.0, 3.0, 2.0, 50.0)
    assert s.damping is Damping.TARGET and s.limits and s.separation


def test_paper_preset_is_the_printed_law() -> None:
    s = preset("paper")
    assert s.length_scale_m == 1.0 and s.damping is Damping.ABSOLUTE
    assert not s.limits and not s.separation
    params = ControlParams.from_settings(s)
    assert params.v_max == float("inf") and params.a_max == float("inf")
    with pytest.raises(KeyError):
        preset("fast")


@pytest.mark.parametrize(
    ("override", "field"),
    [("k1=0", "k1"), ("length_scale_m=-3", "length_scale_m"), ("d_sepp=2", "d_sepp")],
)
def test_bad_values_name_the_field(override: str, field: str) -> None:
    with pytest.raises(SettingsError) as err:
        load_settings(ControlSettings, overrides=[override])
    assert err.value.problems[0].field == field


def test_public_names() -> None:
    assert all(hasattr(control, name) for name in control.__all__)
    for name in ("control_step", "control_step_batched", "ControlSettings", "Setpoint"):
        assert name in control.__all__
