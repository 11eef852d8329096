"""The operator's word from another terminal: status, hold and land against a flying mission."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gcs.mission import Phase

from .conftest import Mission


def operator(mission: Mission, *words: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "infoswarm.cli", *words, "--mission", mission.stack.keys.mission,
         *mission.stack.operator_args()],
        capture_output=True, text=True, timeout=60,
    )


@pytest.mark.slow
@pytest.mark.timeout(360)
@pytest.mark.demo(uavs=3, duration_s=600.0)
def test_status_hold_and_land_from_another_terminal(mission: Mission) -> None:
    svc = mission.service
    mission.tick_until(lambda: svc.phase is Phase.FORMATION, 120, "the formation phase")
    flying = list(svc.machine.uav_ids)

    status = operator(mission, "status")
    assert status.returncode == 0, status.stderr
    assert "ground service: up" in status.stdout
    for uid in flying:
        assert f"│ {uid} " in status.stdout

    hold = operator(mission, "hold")
    for uid in flying:
        assert f"UAV {uid}: accepted" in hold.stdout, hold.stdout + hold.stderr
    grounded = [u for u in range(3) if u not in flying]
    for uid in grounded:  # a UAV the plan left on the ground says why it does not hold
        assert f"UAV {uid}: refused (not flying" in hold.stdout, hold.stdout
    assert hold.returncode == (1 if grounded else 0)
    mission.tick_until(lambda: svc.phase is Phase.HOLD, 10, "the ground service following")
    for _ in range(10):
        svc.tick()
    holds = [e for e in svc.machine.events if e.phase is Phase.HOLD]
    assert len(holds) == 1  # re-sent until answered, acted on once

    land = operator(mission, "land")
    for uid in flying:
        assert f"UAV {uid}: accepted" in land.stdout, land.stdout + land.stderr
    mission.tick_until(lambda: svc.phase is Phase.DONE, 90, "every UAV landed and disarmed")

    refused = operator(mission, "hold", "--uav", "200")
    assert refused.returncode == 1
    assert "UAV 200: no acknowledgement" in refused.stdout
