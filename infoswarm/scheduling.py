"""A process's share of a shared machine: its nice value and, under Linux's autogroup, its
scheduling group's (sched(7)).

Linux's autogroup (``CONFIG_SCHED_AUTOGROUP``, on in most distributions' kernels) shares
the processor first between sessions' groups, each weighted by its group's nice value, and
only then between a group's threads by theirs: a process's own nice value is worth nothing
against a process of another session. The demo starts each child in a session of its own,
so a child's share is its group's. The simulation's choices of who runs first on one
machine (``DemoSettings.world_priority``, ``DemoSettings.companion_nice``) set both.
"""

from __future__ import annotations

import os
from pathlib import Path

AUTOGROUP = Path("/proc/self/autogroup")
AUTOGROUP_ENABLED = Path("/proc/sys/kernel/sched_autogroup_enabled")


def autogroup_enabled() -> bool:
    try:
        return AUTOGROUP_ENABLED.read_text().strip() == "1" and AUTOGROUP.exists()
    except OSError:
        return False  # no autogroup in this kernel: the process's nice value is what counts


def set_group_nice(nice: int) -> str:
    """Set this process's scheduling group's nice value if it leads its own session (a
    process that does not leaves its session's group as it is: it would move the shell it
    was started from); what happened, as words to append to a sentence ("" without
    autogroup)."""
    if not autogroup_enabled():
        return ""
    if os.getsid(0) != os.getpid():
        return (" (its session's scheduling group left as it is: this process does not "
                "lead its session)")
    try:
        AUTOGROUP.write_text(f"{nice}\n")
    except OSError as exc:
        return f" (its scheduling group's nice refused: {exc.strerror})"
    return " and its scheduling group's"


def group_nice(pid: int) -> int | None:
    """The nice value of process ``pid``'s scheduling group (``/proc/<pid>/autogroup``:
    "/autogroup-42 nice 5"); None without autogroup, for the kernel's default group (it
    reads without a nice) or once the process is gone."""
    if not autogroup_enabled():
        return None
    try:
        words = Path(f"/proc/{pid}/autogroup").read_text().split()
    except OSError:
        return None
    try:
        return int(words[-1]) if len(words) >= 3 and words[-2] == "nice" else None
    except ValueError:
        return None
