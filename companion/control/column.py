"""Whether a UAV may land straight down: no UAV it knows of below it in its column.

An autopilot lands straight down from where it is (PX4's LAND, ArduPilot's LAND). The
mission's own landing spreads the formation into columns first (:mod:`gcs.landing`), but a
land can come by other ways: the operator's land or abort (straight to the companions, the
ground service only hears it), a failed mission, the ground-lost failsafe. From a dense
formation, or after the swarm held where it was, the upper UAV of a stacked pair would come
down on the lower one (a 48-UAV run landed one 0.11 m across and 2 m above another).

So the companion checks its column before it lands: :func:`landing_blockers` names every
UAV it has heard (the graph's neighbours at the control rate, the others in the ground's
swarm picture, the landed ones too: a companion publishes its state on the ground) that
is *below* it and closer than ``across_m`` horizontally. A UAV silent for longer than
``stale_s`` counts with every place it can be in (the stop segment of
:mod:`companion.control.silent`: it is that much wider). "Below" orders by height, then by
id, as the ground's :func:`gcs.landing.stacked_holds` does, so that of a stacked pair
exactly one holds, whichever of the two decides first; and with the same positions the
UAVs that hold are exactly those the ground would hold.

When no ground service is there to move a UAV that holds (the ground-lost failsafe's land or
return: :func:`return_blockers` is the climb's check),
:func:`clear_column` finds it a column of its own, as the ground's ``clear_places`` does
for the mission's landing: the nearest point at its own height, on the rings of
:func:`infoswarm.columns.ring_points_about`, at least a clearance across from every UAV it
has heard (a silent one from its whole stop segment). The companion flies there by the
formation law (:func:`infoswarm.columns.relocation_plan`) and lands (returns) from there.

Pure: times are given, never read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from companion.control.silent import stop_segment
from companion.control.types import HeardState, Vec3
from infoswarm.columns import ring_points_about


@dataclass(frozen=True, slots=True)
class Blocker:
    """A UAV in the column: how far across (from the nearest place it can be) and how far
    below (its lowest place; negative: above, by its highest), m."""

    uav_id: int
    across_m: float
    below_m: float

    def describe(self) -> str:
        where = "below" if self.below_m >= 0.0 else "above"
        height = abs(self.below_m)
        return f"UAV {self.uav_id} {self.across_m:.1f} m across and {height:.1f} m {where}"


def landing_blockers(
    own: int,
    position: Vec3,
    heard: Mapping[int, HeardState],
    now: float,
    across_m: float,
    stale_s: float,
    coast_s: float,
    a_brake: float,
) -> list[Blocker]:
    """The UAVs of ``heard`` (by id, the newest state of each) that UAV ``own`` at
    ``position`` would land onto: lower than it (at equal height, a lower id) and closer
    than ``across_m`` across. A state older than ``stale_s`` at ``now`` stands for its stop
    segment (``coast_s``, ``a_brake``: :func:`companion.control.silent.stop_segment`); a
    state that is not finite is left out. Nearest across first."""
    return _blockers(own, position, heard, now, across_m, stale_s, coast_s, a_brake, up=False)


def return_blockers(
    own: int,
    position: Vec3,
    heard: Mapping[int, HeardState],
    now: float,
    across_m: float,
    stale_s: float,
    coast_s: float,
    a_brake: float,
) -> list[Blocker]:
    """The UAVs of ``heard`` that UAV ``own`` at ``position`` would climb into on a return:
    higher than it (at equal height, a higher id: the order of :func:`landing_blockers`
    turned over) and closer than ``across_m`` across. An autopilot's return climbs straight
    up to its return altitude before it flies home, so of a stacked pair the upper one may
    go and the lower one holds (had it gone too, both would end at one altitude in one
    place). Stale states and the rest as :func:`landing_blockers`; ``below_m`` is negative
    (above, by its highest place). Nearest across first."""
    return _blockers(own, position, heard, now, across_m, stale_s, coast_s, a_brake, up=True)


def _blockers(own: int, position: Vec3, heard: Mapping[int, HeardState], now: float,
              across_m: float, stale_s: float, coast_s: float, a_brake: float, up: bool
              ) -> list[Blocker]:
    """The UAVs in ``own``'s column, closer than ``across_m`` across: those below it (by
    (lowest height, id)), or with ``up`` those above it (by (highest height, id))."""
    x, y, z = position
    out: list[Blocker] = []
    for uav, state in heard.items():
        if uav == own:
            continue
        ends = _extent(state, now, stale_s, coast_s, a_brake)
        if ends is None:
            continue
        height = max(end[2] for end in ends) if up else min(end[2] for end in ends)
        if ((height, uav) <= (z, own)) if up else ((height, uav) >= (z, own)):
            continue
        across = _across_segment((x, y), ends[0], ends[-1])
        if across < across_m:
            out.append(Blocker(uav, across, z - height))
    return sorted(out, key=lambda b: (b.across_m, b.uav_id))


def _extent(state: HeardState, now: float, stale_s: float, coast_s: float, a_brake: float
            ) -> tuple[Vec3, ...] | None:
    """Where a heard UAV can be: its position, or over its stop segment once its state is
    older than ``stale_s``; None if the state is not finite (it says nothing of where)."""
    ends: tuple[Vec3, ...] = (state.position,) if now - state.stamp <= stale_s else (
        stop_segment(state, coast_s, a_brake))
    return ends if all(math.isfinite(c) for end in ends for c in end) else None


def _across_segment(p: tuple[float, float], a: Vec3, b: Vec3) -> float:
    """The horizontal distance from ``p`` to the segment ``a``-``b`` seen from above."""
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy)
                                               / length2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def clear_column(
    own: int,
    position: Vec3,
    heard: Mapping[int, HeardState],
    now: float,
    clearance_m: float,
    stale_s: float,
    coast_s: float,
    a_brake: float,
    rings: int = 8,
) -> Vec3 | None:
    """Where UAV ``own`` at ``position`` can land from, down a column of its own: the
    nearest point at its own height, on rings about it (radius ``k c / 2``, ``k =
    1..rings``, as the ground's ``gcs.landing.clear_places``), at least ``clearance_m``
    across from every UAV of ``heard`` (below it or above: it flies among them, and must
    not block another's column either); a state older than ``stale_s`` from its whole
    stop segment (as :func:`landing_blockers`). None when no such point is within the
    rings. A state that is not finite is left out."""
    segments: list[tuple[Vec3, Vec3]] = []
    for uav, state in heard.items():
        if uav == own:
            continue
        ends = _extent(state, now, stale_s, coast_s, a_brake)
        if ends is not None:
            segments.append((ends[0], ends[-1]))
    x, y, z = position
    for c in ring_points_about(x, y, 0.5 * clearance_m, rings):
        if all(_across_segment(c, a, b) >= clearance_m for a, b in segments):
            return c[0], c[1], z
    return None
