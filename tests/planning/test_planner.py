"""plan_formation: the contract other parts rely on, and the figures it promises."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planning import VARIANTS, PlanningResult, PlanSettings, plan_formation
from gcs.planning.figures import formation_logdet
from infoswarm.domain.plan import Plan


def test_every_variant_is_a_valid_plan(result: PlanningResult) -> None:
    assert set(VARIANTS) <= set(result.variants)
    for name, plan in result.variants.items():
        assert isinstance(plan, Plan) and plan.variant == name
        assert Plan.from_json(plan.to_json()) == plan
        assert 0 <= plan.leader < plan.size
    assert result.plan is result.variants["refined"]


def test_flips_keep_log_det_and_refinement_stays_within_tolerance(
    result: PlanningResult, settings: PlanSettings
) -> None:
    f = result.figures
    for name in ("alg2_sector", "alg2_exact"):
        assert f[name].logdet_f == pytest.approx(f["alg1"].logdet_f, rel=1e-9)
    tol = settings.formation.refine_logdet_tolerance
    assert f["refined"].logdet_f >= f["alg1"].logdet_f * (1 - tol)
    # on the fine (resolution-independent) Gamma the refinement never loses to the uniform
    # enclosure and gains on Gamma or minimum SINR, or it is the uniform enclosure itself
    # (issue 9: no formation recommended on a gain that vanishes there)
    ref, uni = f["refined"], f["uniform"]
    assert ref.gamma_fine >= uni.gamma_fine - 1e-9
    assert ref.sinr_min_db >= uni.sinr_min_db - 1e-9
    assert ref.logdet_f >= uni.logdet_f - 1e-9 or np.allclose(
        result.formations["refined"].r, result.formations["uniform"].r)
    gains = (ref.gamma_fine > uni.gamma_fine + 1e-9, ref.sinr_min_db > uni.sinr_min_db + 1e-9)
    assert any(gains) or np.allclose(result.formations["refined"].r,
                                     result.formations["uniform"].r)
    # and never loses to its own start on (fine Gamma, min SINR)
    assert (ref.gamma_fine, ref.sinr_min_db) >= (
        f["alg2_exact"].gamma_fine, f["alg2_exact"].sinr_min_db)


def test_figures_match_the_plan(result: PlanningResult, settings: PlanSettings) -> None:
    for name, plan in result.variants.items():
        sensors = np.array([0 if s.sensor == "camera" else 1 for s in plan.slots], np.int8)
        assert plan.figures.logdet_f == pytest.approx(
            formation_logdet(plan.offsets(), sensors, settings), rel=1e-12), name
        gaps = np.linalg.norm(plan.offsets()[:, None] - plan.offsets()[None], axis=-1)
        gaps[np.diag_indices(plan.size)] = np.inf
        assert gaps.min() >= settings.allocation.d_sep_m - 1e-9, name


def test_ground_variant_and_ground_setting_keep_uavs_above_the_target() -> None:
    res = plan_formation(PlanSettings(ground=True))
    assert np.all(res.variants["ground"].offsets()[:, 2] >= -1e-9)
    assert res.plan.ground and np.all(res.plan.offsets()[:, 2] >= -1e-9)


def test_same_settings_same_plans(settings: PlanSettings, result: PlanningResult) -> None:
    again = plan_formation(settings)
    assert again.variants == result.variants


def test_target_offsets_are_relative_to_the_target() -> None:
    moved = plan_formation(PlanSettings(target_enu_m=(100.0, -50.0, 30.0)))
    base = plan_formation(PlanSettings())
    assert moved.plan.target == (100.0, -50.0, 30.0)
    np.testing.assert_allclose(moved.plan.offsets(), base.plan.offsets())
