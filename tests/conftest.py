"""Fixtures every test folder shares."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from companion.testing import Network


@pytest.fixture
def network() -> Iterator[Network]:
    """A Zenoh router on loopback and the sessions of a test (closed at its end)."""
    n = Network()
    try:
        yield n
    finally:
        n.close()
