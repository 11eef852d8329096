"""The plan type: what it refuses, and that it survives a JSON round trip."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from infoswarm.domain.plan import Plan, Sensor


def plan_dict(m: int = 3, **changes: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "plan_id": "t1",
        "created_unix": 1.0,
        "variant": "test",
        "target": (0.0, 0.0, 10.0),
        "slots": [
            {"index": i, "sensor": "camera" if i else "lidar", "offset": (6.0 * i, 1.0, 2.0)}
            for i in range(m)
        ],
        "edges": [(i, i + 1) for i in range(m - 1)],
        "leader": 0,
        "figures": {
            "logdet_f": 20.0,
            "objective_j": 15.0,
            "gamma": 0.8,
            "sinr_mean_db": 30.0,
            "sinr_min_db": 25.0,
            "sinr_floor_met": True,
        },
    }
    data.update(changes)
    return data


def test_round_trip_json(tmp_path: Path) -> None:
    plan = Plan.model_validate(plan_dict(4))
    path = tmp_path / "plan.json"
    plan.save(path)
    again = Plan.load(path)
    assert again == plan
    assert again.slots[0].sensor is Sensor.LIDAR
    np.testing.assert_array_equal(again.offsets(), plan.offsets())
    assert again.neighbours(1) == (0, 2)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"leader": 5}, "leader 5 is not a slot"),
        ({"edges": [(0, 1)]}, "must be connected"),
        ({"edges": [(0, 1), (1, 2), (1, 0)]}, "must satisfy 0 <= i < j"),
        ({"edges": [(0, 1), (1, 2), (0, 1)]}, "listed twice"),
        ({"target": (0.0, float("nan"), 0.0)}, "finite"),
        ({"figures": {"logdet_f": float("-inf"), "objective_j": 0.0, "gamma": 0.0,
                      "sinr_mean_db": None, "sinr_min_db": None, "sinr_floor_met": True}},
         "finite number"),
        ({"slots": []}, "at least 1"),
        ({"schema_version": 2}, "schema_version"),
    ],
)
def test_refuses_inconsistent_plans(changes: dict[str, Any], words: str) -> None:
    with pytest.raises(ValidationError, match=words):
        Plan.model_validate(plan_dict(3, **changes))


def test_refuses_two_slots_for_one_uav() -> None:
    data = plan_dict(3)
    data["slots"][0]["uav_id"] = 7
    data["slots"][2]["uav_id"] = 7
    with pytest.raises(ValidationError, match="two slots"):
        Plan.model_validate(data)


def test_refuses_unknown_fields() -> None:
    with pytest.raises(ValidationError, match="Extra inputs"):
        Plan.model_validate(plan_dict(2, colour="red"))
