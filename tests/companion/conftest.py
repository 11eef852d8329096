"""Fixtures of the companion tests (the helpers are in :mod:`companion.testing`).

Everything a fixture opens (Zenoh sessions, companions, their links) is closed at the end
of the test, failed or not.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the tests import companion_kit

from companion.testing import Network, RunningCompanion


@pytest.fixture
def network() -> Iterator[Network]:
    n = Network()
    try:
        yield n
    finally:
        n.close()


@pytest.fixture
def companions() -> Iterator[list[RunningCompanion]]:
    """Append started companions; each is stopped (SIGTERM's path) at the end."""
    started: list[RunningCompanion] = []
    try:
        yield started
    finally:
        for c in started:
            c.stop()
        errors = [e for c in started for e in c.errors]
        if errors:
            raise errors[0]
