"""Above formation.large_swarm_uavs the planner skips the refinement (the flip formation
stands) and draws fewer hemispherical baselines: what lets it plan 48 slots in seconds."""

from __future__ import annotations

import numpy as np

from gcs.planning import PlanSettings, plan_formation


def test_past_the_large_swarm_size_the_flip_formation_stands() -> None:
    small = PlanSettings.model_validate({"formation": {"hemispherical_draws": 12}})
    large = PlanSettings.model_validate({"formation": {
        "hemispherical_draws": 12, "large_swarm_uavs": 2, "large_swarm_draws": 3}})
    a, b = plan_formation(small), plan_formation(large)
    assert a.plan.size == b.plan.size > 2
    np.testing.assert_array_equal(b.formations["refined"].r, b.formations["alg2_exact"].r)
    assert any("refined: skipped" in n for n in b.notes)
    assert not any("refined: skipped" in n for n in a.notes)
    # the variants the paper compares are the same either way
    np.testing.assert_array_equal(a.formations["alg2_sector"].r, b.formations["alg2_sector"].r)
