"""Shared pieces of the mock vehicle's tests: a real pymavlink client on loopback UDP."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # importlib mode: make mock_client importable

from mock_client import Client

from sim_bridge.mock import MockFleet, MockSettings, free_port_block


@pytest.fixture
def fleet_and_client() -> Iterator[tuple[MockFleet, Client]]:
    port = free_port_block(1)
    with (
        MockFleet.start(count=1, base_port=port, settings=MockSettings()) as fleet,
        Client(port) as client,
    ):
        client.wait("HEARTBEAT")
        yield fleet, client
