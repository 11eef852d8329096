"""How the demo runs its companions: one process each, or several whole companions per
process (``infoswarm companions``, :mod:`companion.host`) once the swarm is larger than
one process per companion lets this machine fly.

Measured on the 2-core machine (docs/scale.md): six companion processes
keep every 50 Hz loop on time, twelve do not (each costs 5-8 % of a core, most of it the
cold caches of a process woken 50 times a second). A host of several companions keeps its
code warm. The choice is by size, and the demo says which it made.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import signal
import sys

from infoswarm.scheduling import set_group_nice

ONE_PROCESS_EACH_UP_TO = 6
"""Swarms up to this size get one companion process per UAV (what an aircraft runs)."""
COMPANIONS_PER_HOST = 12
"""Above it, companions per host process (48 UAVs: 4 hosts)."""


def companion_groups(uavs: int, per_process: int | None,
                     min_groups: int = 1) -> list[list[int]]:
    """The UAV ids of each companion process: ``per_process`` each (None: by size), in at
    least ``min_groups`` processes (one host per router of a fleet split over routers)."""
    if per_process is None:
        per_process = 1 if uavs <= ONE_PROCESS_EACH_UP_TO else COMPANIONS_PER_HOST
    hosts = min(uavs, max(min_groups, math.ceil(uavs / per_process)))
    size = math.ceil(uavs / hosts)  # even groups: 48 by 12 is 4 x 12, 13 by 12 is 7 + 6
    return [list(range(k, min(k + size, uavs))) for k in range(0, uavs, size)]


def describe(groups: list[list[int]], secured: bool = False) -> str:
    """What the demo says about it."""
    if all(len(g) == 1 for g in groups):
        return f"{len(groups)} companion processes (one per UAV, as on aircraft)"
    sizes = sorted({len(g) for g in groups})
    each = " or ".join(str(s) for s in sizes)
    return (f"{sum(len(g) for g in groups)} companions in {len(groups)} host processes "
            f"of {each} (simulation: each companion whole, with its own MAVLink link and "
            "Zenoh session" + (", each with its own identity and MAVLink key)" if secured
                               else ")"))


def die_with_parent() -> None:
    """In a demo child, before it runs: SIGTERM it when the demo's process dies, however
    (Linux ``PR_SET_PDEATHSIG``), so that a demo killed outright leaves no fleet of
    companions, mock vehicles and routers flying on a shared machine."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def yield_to_ground(nice: int) -> None:
    """In a companion child, before it runs (after it made its own session): run at
    ``nice``, it and its scheduling group (:mod:`infoswarm.scheduling`), so that on the
    demo's one machine the ground service (and the simulated world) run first. Raising a
    nice value needs no privilege; the demo reads back what took effect and says so."""
    with contextlib.suppress(OSError):  # refused only below the parent's own nice: left there
        os.setpriority(os.PRIO_PROCESS, 0, nice)  # its threads, made later, inherit it
    set_group_nice(nice)


HOMES_PER_ROW = 8
"""Above ONE_PROCESS_EACH_UP_TO UAVs the mock's homes are a grid of rows of this many (5 m
apart), not one line: 48 homes in a line span 235 m, and their ground, raised 0.5 m per
home, would reach 23.5 m, above the formation's lowest slots."""
LARGE_HOME_ALT_STEP_M = 0.05
"""The ground's step from one home to the next in that grid (still different heights, so
a client must use the shared frame; 2.35 m over 48)."""


def mock_layout_args(uavs: int) -> list[str]:
    """The mock's ``--set``s for the home layout at this size (none for a small swarm)."""
    if uavs <= ONE_PROCESS_EACH_UP_TO:
        return []
    return ["--set", f"home_per_row={HOMES_PER_ROW}",
            "--set", f"home_alt_step_m={LARGE_HOME_ALT_STEP_M}"]
