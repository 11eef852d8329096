"""Offboard over real UDP with pymavlink: entry needs a stream, loss falls back to hold."""

from __future__ import annotations

import time

import pytest
from mock_client import Client, Streamer

from sim_bridge.mock import MockFleet
from sim_bridge.mock.enums import MavCmd, MavResult

OFFBOARD = (1, 6, 0)  # DO_SET_MODE params: custom mode enabled, PX4 main mode OFFBOARD


def _airborne(fleet: MockFleet, client: Client) -> None:
    assert client.command(MavCmd.COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
    assert client.command(MavCmd.NAV_TAKEOFF, *([float("nan")] * 7)) == MavResult.ACCEPTED
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", timeout=10.0)


@pytest.mark.slow
def test_offboard_refused_without_a_stream(fleet_and_client: tuple[MockFleet, Client]) -> None:
    fleet, client = fleet_and_client
    _airborne(fleet, client)
    assert client.command(MavCmd.DO_SET_MODE, *OFFBOARD) == MavResult.TEMPORARILY_REJECTED
    assert fleet.truth(0).mode_name == "AUTO.LOITER"
    text = client.wait("STATUSTEXT", 2.0, severity=4)  # WARNING, as PX4 says why
    assert text.text == "offboard refused: no setpoint stream"


@pytest.mark.slow
def test_offboard_flies_the_stream_and_holds_when_it_stops(
    fleet_and_client: tuple[MockFleet, Client],
) -> None:
    fleet, client = fleet_and_client
    _airborne(fleet, client)
    timeout = fleet.settings.flight.offboard_loss_timeout_s
    with Streamer(client) as stream:
        stream.v = (2.0, 0.0, 0.0)
        assert fleet.wait_until(lambda f: f.truth(0).setpoint_age < 0.1, timeout=2.0)
        assert client.command(MavCmd.DO_SET_MODE, *OFFBOARD) == MavResult.ACCEPTED
        assert fleet.wait_until(lambda f: f.truth(0).velocity_ned[0] > 1.9, timeout=5.0)
        assert fleet.truth(0).mode_name == "OFFBOARD"
        last = stream.stop()
    assert fleet.wait_until(lambda f: f.truth(0).mode_name == "AUTO.LOITER", timeout=3.0)
    held_after = time.monotonic() - last
    # one loss timeout after the last setpoint (exactly within one step on the virtual clock:
    # test_vehicle.py); here wall time, so allow for the loop catching up after a stall on a
    # shared machine (it can run late, then briefly faster than the wall clock)
    assert timeout - 0.15 <= held_after < timeout + 0.5, held_after
    reasons = [e.detail for e in fleet.events(0) if e.what == "mode"]
    assert reasons[-1].endswith("(offboard setpoints lost)")
    text = client.wait("STATUSTEXT", 2.0, severity=2)  # CRITICAL: a failsafe
    assert "offboard setpoints lost" in text.text
