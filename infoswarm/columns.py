"""Landing columns, for the ground and the companions alike (pure: no clock, no I/O).

A UAV whose column is blocked (a UAV below it, closer across than the land allows) holds
instead of landing (``companion.control.column``). Someone must then move it to a column
of its own: the ground service in the mission's landing (``gcs.landing.clear_places``,
every held UAV at once), or, when the ground service is gone, the companion itself
(``companion.control.column.clear_column``). Both look for the place on the same rings
(:func:`ring_points_about`) and fly it as the same kind of plan (:func:`relocation_plan`):
an anchored plan, flown by the formation law with its separation keeping, so nothing new
reaches an autopilot.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping

from infoswarm.domain.plan import Plan, Slot

Vec3 = tuple[float, float, float]

LANDING_VARIANT = "landing"
"""The ``variant`` of a landing formation's plan and of a relocation's (the ground's
summary keeps the flown formation's slots apart from them)."""


def ring_points_about(x: float, y: float, step: float, rings: int
                      ) -> Iterator[tuple[float, float]]:
    """``(x, y)``, then rings about it of radius ``k step`` (``k = 1..rings``), each with
    points about ``step`` apart along it (at least 6): nearest first."""
    yield x, y
    for k in range(1, rings + 1):
        r = k * step
        n = max(6, math.ceil(2.0 * math.pi * r / step))
        for i in range(n):
            a = 2.0 * math.pi * i / n
            yield x + r * math.cos(a), y + r * math.sin(a)


def relocation_plan(plan: Plan, places: Mapping[int, Vec3], name: str = "relocate") -> Plan:
    """An anchored plan (about the mission's origin) with one slot per UAV of ``places``,
    at its place, with the sensor it carries in ``plan`` (a UAV of no slot there is
    refused), a chain graph, the lowest id leading: flown as any plan, without a target
    estimate. Its id is ``plan``'s with ``-<name>`` (the ground's and a companion's own
    are told apart)."""
    uavs = sorted(places)
    slots = []
    for k, uav in enumerate(uavs):
        flown = plan.slot_of_uav(uav)
        if flown is None:
            raise ValueError(f"UAV {uav} has no slot in plan {plan.plan_id}")
        slots.append(Slot(index=k, sensor=flown.sensor, offset=places[uav], uav_id=uav))
    return Plan(
        plan_id=f"{plan.plan_id[:63 - len(name)]}-{name}", created_unix=plan.created_unix,
        variant=LANDING_VARIANT, ground=plan.ground, target=(0.0, 0.0, 0.0), anchored=True,
        slots=tuple(slots), edges=tuple((k, k + 1) for k in range(len(uavs) - 1)), leader=0,
        figures=plan.figures,
    )
