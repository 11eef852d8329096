"""Loaded by every child process of ``benchmarks/stalls.py`` (its folder is put first on
``PYTHONPATH``): with ``STALLS_OUT`` set, samples the process's threads and, in a companion
process, counts its ticks and puts (``stall_sampler``). Not for flight."""

from __future__ import annotations

import os

if os.environ.get("STALLS_OUT"):
    from pathlib import Path

    from stall_sampler import Sampler

    _sampler = Sampler(Path(os.environ["STALLS_OUT"]))
    _sampler.hook_companions()
    _sampler.start()
