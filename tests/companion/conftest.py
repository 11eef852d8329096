"""Fixtures of the companion tests (the helpers are in :mod:`companion.testing`).

Everything a fixture opens (mock vehicles, Zenoh sessions, companions, their links) is
closed at the end of the test, failed or not.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from companion.testing import FleetFactory, RunningCompanion, kernel_stamping
from sim_bridge.mock import MockFleet, free_port_block


@pytest.fixture(scope="session")
def stamping() -> Iterator[None]:
    """Linux's receive stamping on for the session (:func:`companion.testing.kernel_stamping`),
    for the tests that hold datagrams in a socket and expect their arrival stamped."""
    with kernel_stamping():
        yield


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


@pytest.fixture
def fleets() -> Iterator[FleetFactory]:
    """``fleets(n, **kw)``: ``n`` mock vehicles on free ports (vehicle i sends to base + i)."""
    started: list[MockFleet] = []

    def start(count: int, **kw: Any) -> MockFleet:
        fleet = MockFleet.start(count=count, base_port=free_port_block(count), **kw)
        started.append(fleet)
        return fleet

    try:
        yield start
    finally:
        for fleet in started:
            fleet.close()
