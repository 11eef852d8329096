"""Planning core: UAV-sensor allocation, flip formation, coverage and SINR (pure numpy).

Public face::

    from gcs.planning import PlanSettings, plan_formation
    result = plan_formation(PlanSettings())
    result.variants["alg2_sector"]   # a infoswarm.domain.plan.Plan
    result.plan                      # the recommended one (settings.recommended)

Modules: ``settings`` (the pydantic settings), ``sensors`` (measurements, Jacobians, FIM),
``grid`` (the candidate set V), ``allocation`` (greedy Alg. 1) and ``baselines`` (exhaustive,
Monte Carlo, particle swarm), ``coverage`` (Gamma), ``comms`` (graph, SINR), ``formation``
(flips, Alg. 2 sector and exact), ``enclosure`` (uniform and hemispherical baselines),
``refine`` (beyond the paper), ``figures`` and ``planner`` (everything as Plans).
"""

from gcs.planning.planner import VARIANTS, PlanningResult, plan_formation
from gcs.planning.settings import PlanSettings

__all__ = ["VARIANTS", "PlanSettings", "PlanningResult", "plan_formation"]
