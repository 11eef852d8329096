"""Fixtures every test folder shares."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from companion.testing import Network
from protocol.keys import MissionKeys
from protocol.testing import LoopbackNet


@pytest.fixture
def network() -> Iterator[Network]:
    """A Zenoh router on loopback and the sessions of a test (closed at its end)."""
    n = Network()
    try:
        yield n
    finally:
        n.close()


@pytest.fixture
def net(request: pytest.FixtureRequest) -> Iterator[LoopbackNet]:
    """Peer sessions on loopback with explicit endpoints (no router), under the test
    module's ``KEYS`` (``MissionKeys("test")`` if it has none); closed even on failure."""
    n = LoopbackNet(getattr(request.module, "KEYS", MissionKeys("test")))
    try:
        yield n
    finally:
        n.close_all()
