"""The status's latency percentiles agree with numpy's (the method they replace)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.latency import percentiles


def test_percentiles_match_numpy_on_random_windows() -> None:
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 7, 499, 500):
        for _ in range(20):
            values = rng.lognormal(-7.0, 0.6, size=n).tolist()
            qs = (0.0, 50.0, 99.0, 100.0, float(rng.uniform(0, 100)))
            got = percentiles(values, qs)
            want = np.percentile(np.asarray(values), qs)
            assert got == pytest.approx(want.tolist(), rel=1e-12, abs=0.0)


def test_percentiles_of_a_known_window() -> None:
    # 1..100: p50 between the 50th and 51st values, p99 0.01 below the last
    assert percentiles(range(1, 101), (50.0, 99.0)) == pytest.approx([50.5, 99.01])


def test_percentiles_refuse_an_empty_window_and_a_bad_rank() -> None:
    with pytest.raises(ValueError, match="no values"):
        percentiles([], (50.0,))
    with pytest.raises(ValueError, match="outside"):
        percentiles([1.0], (101.0,))
