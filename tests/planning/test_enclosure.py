"""Formation baselines: the uniform enclosure and the hemispherical random draws."""

from __future__ import annotations

import numpy as np

import gcs.planning
from gcs.planning import PlanSettings
from gcs.planning.enclosure import hemispherical_draws, uniform_enclosure
from gcs.planning.grid import default_candidates, spherical_to_enu
from gcs.planning.sensors import CAMERA, LIDAR


def test_uniform_enclosure_spacing_range_and_elevation() -> None:
    r = spherical_to_enu(np.array([6.0, 8.0, 10.0, 6.0]), np.radians([10.0, 20, 200, 300]),
                         np.radians([20.0, -10, 0, -20]))
    u = uniform_enclosure(r)
    d = np.linalg.norm(u, axis=1)
    np.testing.assert_allclose(d, 7.5)
    np.testing.assert_allclose(np.degrees(np.arcsin(u[:, 2] / d)), 12.5)
    np.testing.assert_allclose(np.degrees(np.arctan2(u[:, 1], u[:, 0])) % 360,
                               [0.0, 90.0, 180.0, 270.0], atol=1e-9)


def test_hemispherical_draws_keep_sensors_d_sep_and_stay_above() -> None:
    s = PlanSettings()
    upper = default_candidates(s, above_only=True)
    sensors = np.array([LIDAR, CAMERA, CAMERA, CAMERA, CAMERA, CAMERA], dtype=np.int8)
    draws = hemispherical_draws(upper, sensors, 2.0, 30, np.random.default_rng(3))
    assert len(draws) == 30
    assert len({r.tobytes() for r in draws}) == 30  # random, not one formation repeated
    for r in draws:
        assert np.all(r[:, 2] >= -1e-9)
        gaps = np.linalg.norm(r[:, None] - r[None], axis=-1)
        gaps[np.diag_indices(6)] = np.inf
        assert gaps.min() >= 2.0 - 1e-9


def test_public_face() -> None:
    assert sorted(gcs.planning.__all__) == ["PlanSettings", "PlanningResult", "VARIANTS",
                                            "plan_formation"]
