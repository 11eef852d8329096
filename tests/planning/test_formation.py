"""Flip search: the exact search against brute force, the SINR floor, d_sep, ground flips."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gcs.planning import PlanSettings
from gcs.planning.comms import adjacency, plan_sinr
from gcs.planning.coverage import gamma, paper_directions, sensor_fov
from gcs.planning.formation import Problem, check_batch, exact_search, flip, sector_search
from gcs.planning.grid import spherical_to_enu
from gcs.planning.settings import CommsSettings

S = PlanSettings()


def problem(r: np.ndarray, comms: CommsSettings | None = None, d_sep: float = 2.0,
            ground: bool = False) -> Problem:
    sensors = np.zeros(r.shape[0], dtype=np.int8)
    hfov, reach = sensor_fov(sensors, S)
    return Problem(r, hfov, reach, S.coverage, comms or S.comms, d_sep, ground)


def random_formation(rng: np.random.Generator, m: int) -> np.ndarray:
    az = np.radians(10.0 * rng.integers(0, 36, m))
    el = np.radians(rng.choice([-20.0, -10.0, 0.0, 10.0, 20.0], m))
    d = rng.choice([6.0, 8.0, 10.0], m)
    return spherical_to_enu(d, az, el)


def brute_force(p: Problem) -> tuple[float, float, bool]:
    """Oracle: every pattern, no pruning, no symmetry; (Gamma, min SINR, floor met)."""
    m = p.r.shape[0]
    pats = ((np.arange(2**m)[:, None] >> np.arange(m)) & 1).astype(bool)
    pos = flip(p.r, pats, p.ground)
    sinr, sep = check_batch(p, pos)
    g = gamma(pos, p.hfov, p.reach, p.coverage, p.grid)
    ok = sep & (sinr >= p.comms.sinr_min_db - 1e-9)
    if ok.any():
        best_g = g[ok].max()
        return float(best_g), float(sinr[ok & (g >= best_g - 1e-9 * best_g)].max()), True
    best_s = sinr[sep].max()
    return float(g[sep & (sinr >= best_s - 1e-9 * abs(best_s))].max()), float(best_s), False


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("ground", [False, True])
def test_exact_search_matches_brute_force(seed: int, ground: bool) -> None:
    rng = np.random.default_rng(seed)
    r = random_formation(rng, int(rng.integers(3, 9)))
    if ground:
        r[:, 2] = np.abs(r[:, 2])
    p = problem(r, ground=ground)
    res = exact_search(p)
    g, sinr, met = brute_force(p)
    assert res.floor_met == met
    assert res.gamma == pytest.approx(g, abs=1e-9)
    assert res.sinr_min_db == pytest.approx(sinr, abs=1e-9)


def test_exact_search_matches_brute_force_across_chunks() -> None:
    """M = 14: 8,192 distinct patterns, two chunks, so pruning and chunk bounds are used."""
    rng = np.random.default_rng(21)
    az = rng.choice(18, 14, replace=False) * 20.0  # 20 deg apart at least: d_sep can hold
    r = spherical_to_enu(np.full(14, 8.0), np.radians(az),
                         np.radians(rng.choice([-20.0, 20.0], 14)))
    # the paper's 36 directions: this test is about the chunks and the pruning (the brute
    # force's 2^14 x 14 x N intensities would take minutes on N_fine; the search on N_fine
    # is checked against the brute force for M = 3..8 above)
    p = replace(problem(r), dirs=paper_directions(S.coverage))
    res = exact_search(p)
    g, sinr, met = brute_force(p)
    assert res.floor_met == met
    assert res.gamma == pytest.approx(g, abs=1e-9)
    assert res.sinr_min_db == pytest.approx(sinr, abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_alg2_results_hold_the_floor_and_d_sep_or_say_so(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    r = random_formation(rng, 6)
    floor = [10.0, 14.0, 40.0][seed % 3]  # 40 dB cannot be met: the fallback must say so
    p = problem(r, CommsSettings(sinr_min_db=floor))
    for res in (exact_search(p), sector_search(p, 8)):
        sinr, sep = check_batch(p, res.r[None])
        assert res.sinr_min_db == pytest.approx(float(sinr[0]))
        assert res.floor_met == bool(sinr[0] >= floor - 1e-9)  # the flags tell the truth
        assert res.separated == bool(sep[0])
        if res.floor_met and any(res.pattern):
            assert res.separated
        if floor == 40.0:
            assert not res.floor_met


def test_fallback_is_the_largest_minimum_sinr_that_keeps_d_sep() -> None:
    rng = np.random.default_rng(7)
    p = problem(random_formation(rng, 7), CommsSettings(sinr_min_db=60.0))
    res = exact_search(p)
    _, best_sinr, met = brute_force(p)
    assert not met and not res.floor_met
    assert res.sinr_min_db == pytest.approx(best_sinr)


def test_sector_search_never_lowers_gamma_and_keeps_the_floor() -> None:
    for seed in range(10):
        rng = np.random.default_rng(200 + seed)
        p = problem(random_formation(rng, 8))
        start_g = float(gamma(p.r, p.hfov, p.reach, p.coverage, p.grid))
        start_sinr, _ = check_batch(p, p.r[None])
        res = sector_search(p, 8)
        assert res.gamma >= start_g - 1e-12
        if any(res.pattern):  # a flip was accepted: the result is feasible
            assert res.floor_met
        else:
            assert res.sinr_min_db == pytest.approx(float(start_sinr[0]))
        exact = exact_search(p)
        if exact.floor_met and res.floor_met:
            assert exact.gamma >= res.gamma - 1e-9


def test_ground_flip_keeps_every_uav_above_the_target() -> None:
    rng = np.random.default_rng(9)
    r = random_formation(rng, 6)
    r[:, 2] = np.abs(r[:, 2])
    res = exact_search(problem(r, ground=True))
    assert np.all(res.r[:, 2] >= 0)
    np.testing.assert_allclose(np.linalg.norm(res.r, axis=1), np.linalg.norm(r, axis=1))


def test_flip_changes_gamma_only_through_blind_spots() -> None:
    """Spec: each UAV's summed intensity does not depend on its azimuth."""
    rng = np.random.default_rng(11)
    r = random_formation(rng, 6)
    p = problem(r)
    from gcs.planning.coverage import per_direction
    for _ in range(10):
        pat = rng.random(6) < 0.5
        a = per_direction(r, p.hfov, p.reach, p.coverage).sum()
        b = per_direction(flip(r, pat), p.hfov, p.reach, p.coverage).sum()
        assert a == pytest.approx(b, rel=1e-12)


def test_sinr_by_hand_for_three_uavs_in_a_line() -> None:
    comms = CommsSettings(activity=0.5, noise_dbm=-60.0)
    pos = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    adj = adjacency(pos[None])[0]
    assert adj.sum() == 6  # with 3 UAVs the 2 nearest are everyone
    k = (10 ** ((comms.p_tx_dbm - 30) / 10)) * (299_792_458.0 / (4 * np.pi * 2.4e9)) ** 2
    noise = 1e-9
    p = lambda d: k / d**2  # noqa: E731
    # UAV 0 hears 1 (interferer 2) and 2 (interferer 1); its SINR is the worse link
    s01 = p(3.0) / (0.5 * p(10.0) + noise)
    s02 = p(10.0) / (0.5 * p(3.0) + noise)
    got = plan_sinr(pos, adj, comms).per_uav_db[0]
    assert got == pytest.approx(10 * np.log10(min(s01, s02)), abs=1e-9)


def test_graph_adds_spanning_tree_edges_between_clusters() -> None:
    left = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    right = left + np.array([30.0, 0.0, 0.0])
    adj = adjacency(np.concatenate([left, right])[None])[0]
    # the two triangles alone are disconnected; one tree edge joins their closest UAVs
    assert adj[1, 3] and adj[3, 1]
    assert adj.sum() == 2 * (2 * 3 + 1)


def test_graphs_are_connected_and_contain_the_two_nearest() -> None:
    """Against scipy's connected components on random formations (2 to 12 UAVs)."""
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(12)
    for m in range(2, 13):
        pos = rng.normal(0.0, 10.0, (40, m, 3))
        pos[:, : m // 2] += 60.0  # two clusters, often apart in the 2-nearest graph
        adj = adjacency(pos)
        for b in range(40):
            assert connected_components(adj[b], directed=False)[0] == 1
            assert np.array_equal(adj[b], adj[b].T) and not adj[b].diagonal().any()
            d = np.linalg.norm(pos[b][:, None] - pos[b][None], axis=-1)
            np.fill_diagonal(d, np.inf)
            near = np.argsort(d, axis=1)[:, : min(2, m - 1)]
            assert all(adj[b, i, j] for i in range(m) for j in near[i])
