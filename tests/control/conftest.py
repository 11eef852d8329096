"""Plans the control tests fly: the fixture written for this area, and the planner's Alg. 2.

``data/plan_6uav.json``: 6 UAVs (slot 0 a LiDAR, the rest cameras) at 6 m from the target,
|el| = 20 deg, azimuths 0, 60, 130, 190, 250, 310 deg, elevations alternating, joined to
their 2 nearest (a ring), leader slot 0. Its figures are not computed (zeros).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from infoswarm.domain.plan import Plan

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def fixture_plan() -> Plan:
    return Plan.load(DATA / "plan_6uav.json")


@pytest.fixture(scope="session")
def alg2_plan() -> Plan:
    from gcs.planning import PlanSettings, plan_formation

    return plan_formation(PlanSettings()).variants["alg2_sector"]
