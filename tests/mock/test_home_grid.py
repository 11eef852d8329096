"""Homes of a large fleet in rows (home_per_row): 5 m apart east in a row, rows 5 m south,
the ground stepped per vehicle; one row by default."""

from __future__ import annotations

import numpy as np
import pymap3d

from gcs.demo_hosts import mock_layout_args
from sim_bridge.mock.geodesy import default_homes
from sim_bridge.mock.settings import MockSettings


def _ned(settings: MockSettings, count: int) -> np.ndarray:
    b = settings.home
    out = []
    for h in default_homes(settings, count):
        n, e, d = pymap3d.geodetic2ned(h.lat, h.lon, h.alt, b.lat, b.lon, b.alt)
        out.append((n, e, -d))
    return np.array(out)


def test_one_row_by_default_and_rows_when_asked() -> None:
    line = _ned(MockSettings(), 4)
    np.testing.assert_allclose(line[:, :2], [[0, 0], [0, 5], [0, 10], [0, 15]], atol=1e-3)
    np.testing.assert_allclose(line[:, 2], [0.0, 0.5, 1.0, 1.5], atol=1e-3)
    grid = _ned(MockSettings.model_validate({"home_per_row": 3, "home_alt_step_m": 0.05}), 7)
    np.testing.assert_allclose(grid[:, 0], [0, 0, 0, -5, -5, -5, -10], atol=1e-3)
    np.testing.assert_allclose(grid[:, 1], [0, 5, 10, 0, 5, 10, 0], atol=1e-3)
    np.testing.assert_allclose(grid[:, 2], 0.05 * np.arange(7), atol=1e-3)


def test_the_demo_lays_a_large_fleet_out_in_rows() -> None:
    assert mock_layout_args(6) == []
    args = mock_layout_args(48)
    settings = MockSettings.model_validate(dict(a.split("=") for a in args[1::2]))
    homes = _ned(settings, 48)
    assert homes[:, 2].max() < 2.5  # the ground stays below the formation's slots (>= 5 m)
    assert np.ptp(homes[:, 1]) <= 35.0 + 1e-3 and np.ptp(homes[:, 0]) <= 25.0 + 1e-3
