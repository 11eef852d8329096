"""Assigning planned slots to the UAVs that are online (pure, no I/O).

The cost of putting UAV ``u`` in slot ``s`` is the straight-line distance it must fly,
``|p_u - (p_t + r_s)|``; the assignment minimises the total, with sensor types matched
(a camera slot gets a camera UAV). Matching by type splits the problem into one linear
assignment per sensor, each solved exactly by the Hungarian method
(``scipy.optimize.linear_sum_assignment``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from infoswarm.domain.plan import Plan, Sensor
from infoswarm.errors import PlanningError

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OnlineUav:
    """A UAV the ground service can see: its id, its sensor, where it is (ENU, m)."""

    uav_id: int
    sensor: Sensor
    position: tuple[float, float, float]


@dataclass(frozen=True)
class Assignment:
    plan: Plan  # the plan with every slot's uav_id set
    travel_m: dict[int, float]  # per UAV id, the straight-line distance to its slot
    unassigned: tuple[int, ...]  # UAVs online but left without a slot

    @property
    def total_travel_m(self) -> float:
        return float(sum(self.travel_m.values()))


def assign_slots(
    plan: Plan, uavs: Mapping[int, OnlineUav] | list[OnlineUav], target: Array | None = None
) -> Assignment:
    """Give every slot of ``plan`` a UAV of its sensor, minimising total travel.

    ``target`` is the target's position now (defaults to the plan's). Raises
    :class:`PlanningError` when some sensor has more slots than UAVs online.
    """
    fleet = list(uavs.values()) if isinstance(uavs, Mapping) else list(uavs)
    if len({u.uav_id for u in fleet}) != len(fleet):
        raise PlanningError("two online UAVs share an id")
    p_t = np.asarray(plan.target if target is None else target, dtype=np.float64)
    slot_pos = p_t + plan.offsets()
    chosen: dict[int, int] = {}  # slot index -> uav id
    travel: dict[int, float] = {}
    for sensor in Sensor:
        slots = [s.index for s in plan.slots if s.sensor is sensor]
        if not slots:
            continue
        pool = sorted((u for u in fleet if u.sensor is sensor), key=lambda u: u.uav_id)
        if len(pool) < len(slots):
            raise PlanningError(
                f"the plan has {len(slots)} {sensor.value} slots but only {len(pool)} "
                f"{sensor.value} UAVs are online"
            )
        here = np.array([u.position for u in pool], dtype=np.float64)
        cost = np.linalg.norm(here[:, None, :] - slot_pos[slots][None, :, :], axis=2)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            chosen[slots[c]] = pool[r].uav_id
            travel[pool[r].uav_id] = float(cost[r, c])
    dumped = [s.model_copy(update={"uav_id": chosen[s.index]}).model_dump() for s in plan.slots]
    assigned = Plan.model_validate({**plan.model_dump(), "slots": dumped})
    left = tuple(sorted(u.uav_id for u in fleet if u.uav_id not in travel))
    return Assignment(plan=assigned, travel_m=travel, unassigned=left)
