"""End-to-end fixtures: the whole stack on loopback, as the demo runs it."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from gcs.demo import DemoSettings, DemoStack
from gcs.demo_run import ground_settings, release_phase
from gcs.missionlog import MissionLog
from gcs.service import GroundService
from protocol.keys import GCS
from protocol.transport import Transport
from sim_bridge.simulator.scenario import ScenarioSettings
from sim_bridge.target_truth import MovingTarget, TruthPublisher


@dataclass
class Mission:
    stack: DemoStack
    service: GroundService
    truth: TruthPublisher
    log: MissionLog

    def tick_until(self, cond: Callable[[], object], timeout: float, what: str) -> None:
        """Run the ground service's loop until ``cond()`` holds (or fail after ``timeout``)."""
        period = 1.0 / self.service.settings.loop_hz
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"not within {timeout} s: {what} "
                                     f"(phase {self.service.phase.value})")
            self.service.tick()
            time.sleep(period)

    def slot_errors(self) -> dict[int, float]:
        est = self.service.estimate
        views = self.service.fleet.views(time.time(), self.service.plan,
                                         None if est is None else est.position)
        return {u: v.slot_error_m for u, v in views.items() if v.slot_error_m is not None}


@pytest.fixture
def mission(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Mission]:
    """Router, mock vehicles and companions as processes; the ground service in this one."""
    marker = request.node.get_closest_marker("demo")
    demo = DemoSettings(**(marker.kwargs if marker else {}))
    opened: list[Transport] = []
    with DemoStack(demo, tmp_path) as stack:
        stack.start_fleet()
        settings = ground_settings(demo, stack, [])
        gcs_net = stack.open_transport(GCS)
        sim_net = stack.sim_transport()
        opened += [gcs_net, sim_net]
        truth = TruthPublisher(sim_net, MovingTarget(ScenarioSettings(),
                                                     np.asarray(demo.target_start))).start()
        log = MissionLog(tmp_path / "mission.jsonl")
        service = GroundService(settings, gcs_net, log)
        release = release_phase(demo)
        service.phase_listeners.append(lambda p: truth.release() if p is release else None)
        service.start()
        try:
            yield Mission(stack, service, truth, log)
        finally:
            service.close()
            truth.close()
            for t in opened:
                t.close()
            log.close()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "demo(**settings): DemoSettings of the mission fixture")
