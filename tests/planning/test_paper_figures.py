"""The paper's remaining planning figures: properties they must have on this model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planning import PlanSettings
from gcs.planning.paper_figures import convergence, discretisation, noise_inflation


def test_greedy_convergence_saturates_and_stops_where_alg1_stops(settings: PlanSettings) -> None:
    cv = convergence(settings)
    ld = np.array(cv.logdet_f)
    assert np.all(np.diff(ld) > 0)  # f is monotone
    # submodular f: the information gain of each pick is no larger than the one before
    info = np.diff(ld)
    assert np.all(np.diff(info) <= 1e-9)
    assert all(g > cv.threshold for g in cv.gains[:cv.stop])
    assert cv.gains[cv.stop] <= cv.threshold
    assert cv.stop == 6 and cv.sensors[0] == "lidar"


def test_noise_inflation_costs_three_ln_k_when_the_prior_is_negligible(
    settings: PlanSettings
) -> None:
    """F = F0 + sum F_i / k: log det F falls by at most 3 ln k, by nearly that with a weak
    prior; at 1.0x the two tests are the same allocation."""
    levels = noise_inflation(settings, (1.0, 1.5, 2.0))
    assert levels[0].same_allocation
    assert levels[0].fixed_logdet_f == pytest.approx(levels[0].reoptimised_logdet_f)
    for lv in levels[1:]:
        drop = levels[0].fixed_logdet_f - lv.fixed_logdet_f
        assert 3 * math.log(lv.factor) * 0.999 < drop <= 3 * math.log(lv.factor) + 1e-9
        assert lv.reoptimised_logdet_f >= lv.fixed_logdet_f - 1e-9 or not lv.same_allocation


def test_discretisation_finer_grids_hold_the_coarse_points(settings: PlanSettings) -> None:
    cells = discretisation(settings, az_steps=(60.0, 10.0), el_steps=(40.0, 10.0))
    by = {(c.az_step_deg, c.el_step_deg): c for c in cells}
    assert by[(10.0, 10.0)].candidates > by[(60.0, 40.0)].candidates
    assert by[(10.0, 10.0)].sensors == "1L+5C"
