"""The companion's settings: the example file loads, a bad value names its field and range."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.settings import COMPANION_CONTROL, CompanionSettings, Flavour
from infoswarm.config import load_settings
from infoswarm.errors import SettingsError

EXAMPLE = Path(__file__).parents[2] / "deploy" / "companion.example.toml"


def _installed(tmp_path: Path) -> list[str]:
    """Overrides pointing the example's key files (installed by `infoswarm keys`) here."""
    zenoh, key = tmp_path / "uav-3.json5", tmp_path / "uav-3.key"
    zenoh.write_text("{}")
    key.write_text("00" * 32)
    return [f'zenoh.config_file="{zenoh}"', f'mavlink.signing_key_file="{key}"']


def test_example_file_loads_with_overrides(tmp_path: Path) -> None:
    s = load_settings(
        CompanionSettings, EXAMPLE, ["uav_id=9", "mavlink.flavour=ardupilot",
                                     *_installed(tmp_path)], section="companion"
    )
    assert s.uav_id == 9 and s.mavlink.flavour is Flavour.ARDUPILOT
    assert s.zenoh.connect[0].startswith("tls/") and s.mavlink.signing_key_file is not None
    assert s.control.rate_hz == 50.0 and s.limits.max_speed_m_s == 5.0
    assert not s.detections.enabled and s.detections.udp_port == 15000


@pytest.mark.parametrize(
    ("override", "field", "allowed"),
    [
        ("uav_id=300", "uav_id", "<= 255"),
        ("rates.status_hz=0", "rates.status_hz", ">= 0.2"),
        ("failsafe.link_regained_action=fight", "failsafe.link_regained_action", "hold"),
        ("limits.max_speed_m_s=-1", "limits.max_speed_m_s", "> 0"),
        ("geofence.radius=5", "geofence.radius", "unknown setting"),
        ("detections.udp_port=70000", "detections.udp_port", "<= 65535"),
        ("detections.limits.image_width_px=0", "detections.limits.image_width_px", "> 0"),
    ],
)
def test_bad_values_name_field_and_range(
    override: str, field: str, allowed: str, tmp_path: Path
) -> None:
    with pytest.raises(SettingsError) as info:
        load_settings(CompanionSettings, EXAMPLE, [*_installed(tmp_path), override],
                      section="companion")
    problem = info.value.problems[0]
    assert problem.field == field
    assert allowed in problem.allowed


def test_a_partial_control_table_keeps_the_companion_defaults(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[companion]\nuav_id = 1\nsensor = "camera"\n[companion.control]\n'
                   "rate_hz = 40.0\n")
    s = load_settings(CompanionSettings, cfg, section="companion")
    assert s.control.rate_hz == 40.0
    assert s.control.vehicle_lag_s == COMPANION_CONTROL.vehicle_lag_s == 0.3
    assert s.control.separation_reaction_s == COMPANION_CONTROL.separation_reaction_s
