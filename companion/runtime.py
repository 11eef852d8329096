"""Zenoh's own threads in a companion process: one tokio worker for all of Zenoh's work.

Zenoh runs its work on five tokio runtimes (``app``, ``acc``, ``tx``, ``rx`` with two
workers, ``net``), six threads that hand every message from one to the next. A companion
moves about 300 small messages a second, and each hand-over between threads is a wake-up
that runs cold on a shared computer: measured interleaved (docs/companion.md,
"Benchmarks"), Zenoh's threads cost 2.2 % of a core with its defaults and 1.4 % with
every runtime handed over to ``app`` (one worker), a form Zenoh documents for its
``ZENOH_RUNTIME`` variable (RON). Zenoh reads the variable once, when its first session
opens, so it is set before that, for the whole process, and never over a value the
environment already gives (a deployment's own choice wins).
"""

from __future__ import annotations

import logging
import os
from collections.abc import MutableMapping

log = logging.getLogger(__name__)

ZENOH_RUNTIME_ENV = "ZENOH_RUNTIME"
ONE_WORKER = (
    "(rx: (handover: app), tx: (handover: app), acc: (handover: app), net: (handover: app))"
)
"""Every Zenoh runtime handed over to ``app``, which keeps its default single worker."""


def apply_zenoh_runtime(
    spec: str | None, environ: MutableMapping[str, str] = os.environ
) -> str | None:
    """Put ``spec`` into ``ZENOH_RUNTIME`` unless the environment sets it already (or
    ``spec`` is None: Zenoh's defaults). Returns the value in force (None: Zenoh's own)."""
    given = environ.get(ZENOH_RUNTIME_ENV)
    if given is not None:
        if spec is not None and given != spec:
            log.info("%s from the environment: %s", ZENOH_RUNTIME_ENV, given)
        return given
    if spec is not None:
        environ[ZENOH_RUNTIME_ENV] = spec
    return spec
