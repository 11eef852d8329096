"""Alg. 1: the batched gain, monotone submodular f, the (1 - 1/e) bound, the constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.planning import PlanSettings
from gcs.planning.allocation import (
    Limits,
    exclude_after_pick,
    greedy,
    information_gains,
    local_search,
)
from gcs.planning.baselines import exhaustive, monte_carlo, particle_swarm, single_modality
from gcs.planning.grid import CandidateSet, benchmark_points, candidates, default_candidates
from gcs.planning.planner import limits_of
from gcs.planning.sensors import CAMERA, LIDAR, logdet, prior_information

F0 = prior_information(5.0)
V = default_candidates(PlanSettings())


def f_of(c: CandidateSet, chosen: list[int]) -> float:
    return float(logdet(F0 + c.f[np.array(chosen, dtype=np.int64)].sum(axis=0)))


def test_batched_gain_is_the_log_det_difference() -> None:
    rng = np.random.default_rng(4)
    chosen = list(rng.choice(V.size, 4, replace=False))
    f = F0 + V.f[np.array(chosen)].sum(axis=0)
    direct = logdet(f[None] + V.f) - logdet(f)
    np.testing.assert_allclose(information_gains(V.f, f), direct, rtol=1e-9, atol=1e-9)
    # and the lemma's other side: log det(I_m + A F^-1 A^T), m = 2 (camera) or 3 (LiDAR)
    inner = np.eye(3) + V.a @ np.linalg.inv(f) @ np.swapaxes(V.a, 1, 2)
    np.testing.assert_allclose(information_gains(V.f, f), logdet(inner), rtol=1e-9, atol=1e-9)


subsets = st.lists(st.integers(0, V.size - 1), min_size=0, max_size=12, unique=True)


@settings(max_examples=60, deadline=None)
@given(base=subsets, extra=subsets, v=st.integers(0, V.size - 1))
def test_log_det_is_monotone_and_submodular(base: list[int], extra: list[int], v: int) -> None:
    """S subset of T: f(T) >= f(S), and f(S + v) - f(S) >= f(T + v) - f(T)."""
    small = base
    large = base + [e for e in extra if e not in base]
    tol = 1e-9 * (1 + abs(f_of(V, large)))
    assert f_of(V, large) >= f_of(V, small) - tol
    if v in large:
        return
    gain_small = f_of(V, [*small, v]) - f_of(V, small)
    gain_large = f_of(V, [*large, v]) - f_of(V, large)
    assert gain_small >= gain_large - tol


@pytest.mark.parametrize("k", [2, 3, 4, 5])
def test_greedy_meets_the_one_minus_one_over_e_bound_on_f(
    small_v: CandidateSet, k: int, record_property: pytest.RecordProperty
) -> None:
    """The bound holds for f = log det F with |U| = k, measured above f(empty) = log det F0."""
    lim = Limits(n_max=8, d_sep_m=2.0)
    g = greedy(small_v, F0, lim, threshold=None, with_costs=False, size=k)
    opt = exhaustive(small_v, F0, lim, size=k)
    base = float(logdet(F0))
    assert len(g.chosen) == len(opt.chosen) == k
    ratio = (g.logdet_f - base) / (opt.logdet_f - base)
    record_property(f"f_ratio_k{k}", ratio)
    assert ratio >= 1 - 1 / math.e
    assert g.logdet_f <= opt.logdet_f + 1e-9  # exhaustive is the optimum


def test_greedy_j_against_the_exhaustive_optimum(
    small_v: CandidateSet, small_settings: PlanSettings, record_property: pytest.RecordProperty
) -> None:
    """No guarantee holds for J (the costs make it non-monotone): the ratio is measured."""
    lim = limits_of(small_settings)
    g = greedy(small_v, F0, lim, threshold=small_settings.allocation.threshold)
    opt = exhaustive(small_v, F0, lim)
    record_property("j_ratio", g.objective_j / opt.objective_j)
    assert opt.objective_j >= g.objective_j - 1e-9
    assert g.objective_j / opt.objective_j > 0.9


def test_local_search_reaches_the_exhaustive_optimum_of_j(
    small_v: CandidateSet, small_settings: PlanSettings, record_property: pytest.RecordProperty
) -> None:
    lim = limits_of(small_settings)
    g = greedy(small_v, F0, lim, threshold=small_settings.allocation.threshold)
    ls = local_search(small_v, F0, lim, g)
    opt = exhaustive(small_v, F0, lim)
    record_property("local_search_j_ratio", ls.objective_j / opt.objective_j)
    assert ls.objective_j >= g.objective_j
    assert ls.objective_j >= 0.95 * opt.objective_j  # the quality target
    assert ls.objective_j <= opt.objective_j + 1e-9


def _min_gap(c: CandidateSet, chosen: tuple[int, ...]) -> float:
    r = c.r[np.array(chosen)]
    gaps = np.linalg.norm(r[:, None] - r[None], axis=-1)
    gaps[np.diag_indices(len(chosen))] = np.inf
    return float(gaps.min())


@pytest.mark.parametrize("d_sep", [2.0, 5.0, 9.0])
def test_every_method_keeps_d_sep_and_one_uav_per_point(d_sep: float) -> None:
    lim = Limits(n_max=10, d_sep_m=d_sep)
    rng = np.random.default_rng(5)
    results = [
        greedy(V, F0, lim, threshold=0.17),
        greedy(V, F0, lim, threshold=None, with_costs=False, size=6),
        monte_carlo(V, F0, lim, 2, 20, rng),
        particle_swarm(V, F0, lim, 6, 4, rng),
        local_search(V, F0, lim, greedy(V, F0, lim, threshold=0.17)),
    ]
    for a in results:
        if len(a.chosen) > 1:
            assert _min_gap(V, a.chosen) >= d_sep - 1e-9
            assert len(set(V.point[np.array(a.chosen)])) == len(a.chosen)


def test_fleet_caps_and_single_modalities() -> None:
    capped = greedy(V, F0, Limits(10, 2.0, camera_max=2, lidar_max=1), threshold=-np.inf)
    sensors = V.sensor[np.array(capped.chosen)]
    assert np.sum(sensors == CAMERA) == 2 and np.sum(sensors == LIDAR) == 1
    lim = Limits(10, 2.0)
    assert set(V.sensor[list(single_modality(V, F0, lim, CAMERA, 0.17).chosen)]) == {CAMERA}
    assert set(V.sensor[list(single_modality(V, F0, lim, LIDAR, 0.17).chosen)]) == {LIDAR}


def test_greedy_stops_at_the_threshold_and_n_max() -> None:
    a = greedy(V, F0, Limits(10, 2.0), threshold=0.17)
    assert all(g > 0.17 for g in a.gains)
    assert len(a.chosen) < 10  # with the defaults it is rho that stops it
    available = np.ones(V.size, dtype=bool)
    for v in a.chosen:
        exclude_after_pick(V, available, v, 2.0)
    nxt = information_gains(V.f, F0 + V.f[np.array(a.chosen)].sum(0)) - V.cost
    assert nxt[available].max() <= 0.17  # no remaining candidate is worth its cost
    assert len(greedy(V, F0, Limits(3, 2.0), threshold=-np.inf).chosen) == 3


def test_default_allocation_is_one_lidar_and_cameras_at_d_min() -> None:
    """Spec: one LiDAR (the first pick) and otherwise cameras, at d_min with |el| = 20 deg."""
    a = greedy(V, F0, Limits(10, 2.0), threshold=0.17)
    r = V.r[np.array(a.chosen)]
    assert V.sensor[a.chosen[0]] == LIDAR
    assert np.sum(V.sensor[np.array(a.chosen)] == LIDAR) == 1
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 6.0)
    np.testing.assert_allclose(np.abs(np.degrees(np.arcsin(r[:, 2] / 6.0))), 20.0)


def test_benchmark_grid_has_the_papers_size() -> None:
    assert candidates(benchmark_points(), PlanSettings()).size == 1368
