"""What a long-running process does once it has started, before its loop."""

from __future__ import annotations

import gc


def freeze_startup_objects() -> None:
    """Move everything allocated so far (modules, settings, the sessions' objects: about
    200 000 in a companion, more in the ground service with the planner's libraries) out of
    the garbage collector's reach: a loop allocates and frees small objects, and each of
    the collector's oldest-generation passes would walk them all again
    (docs/companion.md, "Where the CPU goes")."""
    gc.collect()
    gc.freeze()
