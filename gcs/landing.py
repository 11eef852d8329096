"""Where the UAVs land from: the formation spread into columns before the land command
(pure: no clock, no I/O).

An autopilot lands straight down from where it is (PX4's LAND, ArduPilot's LAND). The
planner keeps ``d_sep`` between slots in three dimensions, so a dense formation stacks
slots above one another: at 24 UAVs the 6 m shell about the target holds eleven pairs of
slots 2.1 m apart in height and 0 m apart across. Landed from there, the upper UAV of a
pair comes down on the lower one (the 24-UAV demo's closest pass, 0.59 m, was in the
landing).

So before the land command the mission flies a *landing formation* when, and only when,
two of the formation's columns (slots seen from above) are closer than
:attr:`LandingSettings.clearance_m`: the same slots, the same UAVs, the same graph and
leader, each slot at its own height, but its horizontal place moved to a point of rings
about the target whose points are all at least the clearance apart, by least total squared
travel (Hungarian, as the slot assignment). Each UAV then lands down a column of its own.
The companions fly it as any new plan (the formation law with its assembly and separation
keeping), so nothing new reaches an autopilot.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import linear_sum_assignment

from infoswarm.columns import LANDING_VARIANT, ring_points_about
from infoswarm.domain.plan import Plan

Array = npt.NDArray[np.float64]
Vec3 = tuple[float, float, float]



class LandingSettings(BaseModel):
    """How the formation spreads before it lands (``[gcs.landing]``)."""

    model_config = ConfigDict(extra="forbid")

    spread: bool = Field(
        default=True, description="fly a landing formation first when columns are too close"
    )
    clearance_m: float = Field(
        default=4.0, gt=0.0, le=50.0,
        description="least horizontal distance between two landing columns, m (chosen: "
        "2 d_sep, d_sep plus as much again for the autopilot's horizontal drift while it "
        "lands)",
    )
    tolerance_m: float = Field(
        default=1.0, gt=0.0, le=10.0,
        description="every UAV this close to its landing slot: the land command goes out, m "
        "(chosen: a quarter of the clearance)",
    )
    timeout_s: float = Field(
        default=30.0, gt=0.0, le=600.0,
        description="the landing formation not reached by then: land anyway, with a notice, s",
    )
    stacked_m: float = Field(
        default=2.0, gt=0.0, le=50.0,
        description="landing without the landing formation, a UAV this close across to a "
        "lower one (or one landed) holds instead: it would come down on it, m (chosen: "
        "d_sep)",
    )


def closest_columns_m(offsets: Array) -> float:
    """The least horizontal distance between two of the slots (inf for one slot)."""
    xy = np.asarray(offsets, dtype=np.float64)[:, :2]
    if len(xy) < 2:
        return math.inf
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    d[np.diag_indices(len(xy))] = math.inf
    return float(d.min())


def ring_points(count: int, inner_radius_m: float, clearance_m: float) -> Array:
    """At least ``count`` points on concentric rings about the origin, ``(K, 2)``, every two
    at least ``clearance_m`` apart.

    Ring ``k`` has radius ``r_k = r_0 + k c`` (``r_0`` at least ``c``) and the most points
    whose chord ``2 r_k sin(pi / n)`` is at least ``c``; two points on different rings are
    at least their radii's difference, ``c``, apart.
    """
    if count < 1:
        return np.zeros((0, 2))
    c = clearance_m
    r = max(inner_radius_m, c)
    out: list[Array] = []
    total = 0
    k = 0
    while total < count:
        n = max(1, math.floor(math.pi / math.asin(min(1.0, c / (2.0 * r)))))
        phase = 0.5 * (k % 2) * 2.0 * math.pi / n  # stagger the rings
        ang = phase + 2.0 * math.pi * np.arange(n) / n
        out.append(np.column_stack([r * np.cos(ang), r * np.sin(ang)]))
        total += n
        r += c
        k += 1
    return np.vstack(out)


def landing_offsets(offsets: Array, clearance_m: float) -> Array | None:
    """The landing formation's offsets ``(M, 3)`` for the slot offsets ``offsets`` (about
    the target, ENU m), or None when the formation's columns are already ``clearance_m``
    apart. Heights are kept; the horizontal places are ring points, assigned by least
    total squared horizontal travel."""
    o = np.asarray(offsets, dtype=np.float64)
    if closest_columns_m(o) >= clearance_m:
        return None
    radii = np.linalg.norm(o[:, :2], axis=1)
    points = ring_points(len(o), float(radii.min()), clearance_m)
    cost = np.sum((o[:, None, :2] - points[None, :, :]) ** 2, axis=2)
    rows, cols = linear_sum_assignment(cost)
    out = o.copy()
    out[rows, :2] = points[cols]
    return out


def landing_plan(plan: Plan, settings: LandingSettings, anchor: Vec3) -> Plan | None:
    """``plan`` with its slots moved to the landing formation (same indices, UAVs, graph,
    leader and figures) about the fixed point ``anchor`` (ENU, m: the target estimate when
    the landing begins), or None when no spread is needed or wanted.

    The landing plan is *anchored*: the companions fly it about ``anchor`` without a target
    estimate, so that a swarm that lost the target (every UAV holding in the target-lost
    failsafe) can still spread before it lands."""
    if not settings.spread:
        return None
    spread = landing_offsets(plan.offsets(), settings.clearance_m)
    if spread is None:
        return None
    slots = [s.model_copy(update={"offset": tuple(float(x) for x in spread[s.index])})
             for s in plan.slots]
    return plan.model_copy(update={
        "plan_id": f"{plan.plan_id[:59]}-land", "variant": LANDING_VARIANT,
        "slots": tuple(slots), "target": tuple(float(x) for x in anchor), "anchored": True,
    })


def stacked_holds(flying: Mapping[int, Vec3], landed: Mapping[int, Vec3],
                  across_m: float) -> list[int]:
    """The UAVs of ``flying`` (id -> ENU position) that must not land straight down: closer
    than ``across_m`` horizontally to a UAV below them (flying, landing or held: a held one
    stays where it is) or to one ``landed`` already. The others land together, no two of
    them that close across. Ascending ids."""
    below: list[Vec3] = list(landed.values())
    held: list[int] = []
    for uav, p in sorted(flying.items(), key=lambda kv: (kv[1][2], kv[0])):  # lowest first
        if any(math.hypot(p[0] - q[0], p[1] - q[1]) < across_m for q in below):
            held.append(uav)
        below.append(p)
    return sorted(held)


def clear_places(held: Mapping[int, Vec3], others: Iterable[Vec3], clearance_m: float,
                 rings: int = 8) -> dict[int, Vec3] | None:
    """Where each UAV of ``held`` (id -> ENU position) can land from, down a column of its
    own: at its own height, at least ``clearance_m`` across from every UAV of ``others``
    (landed, landing or flying) and from the other held UAVs' places. Each takes the
    nearest such point of rings about where it is (radius ``k c / 2``, ``k = 1..rings``,
    points about ``c / 2`` apart along each), lowest UAV first; its own column if that is
    clear already. None if one has no such point within the rings.

    The UAVs that held over a lower one (:func:`stacked_holds`, or a companion's own
    column check, ``companion.control.column``) fly there, then land: the landing that
    could not spread, finished without a pilot."""
    taken: list[tuple[float, float]] = [(q[0], q[1]) for q in others]
    out: dict[int, Vec3] = {}
    for uav, (x, y, z) in sorted(held.items(), key=lambda kv: (kv[1][2], kv[0])):
        place = next((c for c in ring_points_about(x, y, 0.5 * clearance_m, rings) if all(
            math.hypot(c[0] - q[0], c[1] - q[1]) >= clearance_m for q in taken)), None)
        if place is None:
            return None
        taken.append(place)
        out[uav] = (place[0], place[1], z)
    return out
