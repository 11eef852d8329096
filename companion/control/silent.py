"""Where a UAV that went silent can be, for separation keeping.

A state older than ``neighbour_stale_s`` leaves the formation sum (the neighbour-stale
failsafe), but the aircraft it came from is still in the air: its companion may have died
(the autopilot flies the last setpoint until its own timeout, PX4's COM_OF_LOSS_T, and then
brakes and hovers in Hold), be starved of the processor, or be cut off from the network
(its own failsafes keep station, then hold). Before, such a UAV left every other UAV's
separation keeping with its last fresh state (``tests/companion/test_silent_neighbour.py``:
a vehicle flew to 0.47 m of where another was last heard hovering).

:func:`silent_obstacles` keeps it as a stationary obstacle on the segment of its possible
positions: from where it was last heard to where it stops if it flew its last velocity
``v`` for the autopilot's timeout ``coast_s`` and then braked at ``a_brake``,
``p + v coast_s + v |v| / (2 a_brake)``. The obstacle is the segment's midpoint, with the
half-length as its ``clearance`` (the separation zone starts that much farther out), at
zero velocity (the law's closing speed is then this UAV's own). Kept until the UAV is
heard again: a hovering vehicle does not go away by itself (one that lands by its own
failsafe is kept clear of all the same, at the cost of a detour).

Pure: times are given, never read.
"""

from __future__ import annotations

import math
from collections.abc import Container, Mapping

from companion.control.types import HeardState, NeighbourKinematics

_STILL: tuple[float, float, float] = (0.0, 0.0, 0.0)


def stop_segment(state: HeardState, coast_s: float, a_brake: float
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """From where ``state`` was taken to where its UAV stops at the latest: flying on at
    its velocity for ``coast_s``, then braking at ``a_brake`` (m/s^2)."""
    (x, y, z), (vx, vy, vz) = state.position, state.velocity
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    reach = coast_s + speed / (2.0 * a_brake)  # seconds' worth of v: coast + v / (2 a)
    return (x, y, z), (x + vx * reach, y + vy * reach, z + vz * reach)


def silent_obstacles(
    heard: Mapping[int, HeardState],
    fresh: Container[int],
    own: int,
    beyond: int,
    now: float,
    stale_s: float,
    coast_s: float,
    a_brake: float,
) -> list[NeighbourKinematics]:
    """Every UAV of ``heard`` (by id, its newest state) but ``own`` and those in ``fresh``
    whose state is more than ``stale_s`` old at ``now``, as an obstacle with index
    ``beyond + id`` (past the plan's slots: kept clear of, never flown with). A state that
    is not finite is left out (it says nothing of where the UAV is)."""
    out: list[NeighbourKinematics] = []
    for uav, state in heard.items():
        if uav == own or uav in fresh or now - state.stamp <= stale_s:
            continue
        (ax, ay, az), (bx, by, bz) = stop_segment(state, coast_s, a_brake)
        if not math.isfinite(ax + ay + az + bx + by + bz):
            continue
        half = 0.5 * math.sqrt((bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2)
        out.append(NeighbourKinematics(beyond + uav, (0.5 * (ax + bx), 0.5 * (ay + by),
                                                       0.5 * (az + bz)), _STILL, half))
    return out
