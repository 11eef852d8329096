"""The CPU time a process (or one of its threads) has used so far, from Linux's /proc."""

from __future__ import annotations

import os
from pathlib import Path


def stat_cpu_seconds(stat: Path) -> float:
    """User + system CPU seconds in a ``/proc/<pid>/stat`` or ``/proc/<pid>/task/<tid>/stat``
    file (its 14th and 15th fields, after the command name's parenthesis). Raises
    ``OSError`` once the process is gone."""
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds process ``pid`` has used so far."""
    return stat_cpu_seconds(Path(f"/proc/{pid}/stat"))
