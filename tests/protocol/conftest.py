"""Fixtures of the protocol tests: real Zenoh sessions on loopback, closed even on failure."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from protocol.keys import MissionKeys
from protocol.testing import LoopbackNet

KEYS = MissionKeys("test")


@pytest.fixture
def net() -> Iterator[LoopbackNet]:
    n = LoopbackNet(KEYS)
    try:
        yield n
    finally:
        n.close_all()
