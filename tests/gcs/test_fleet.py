"""The fleet registry: who is online, with what sensor, and how far from its slot."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.fleet import FleetRegistry
from infoswarm.domain.plan import Plan, Sensor
from protocol.messages import Lifecycle, UavState, UavStatus


def status(uid: int, lifecycle: Lifecycle, armed: bool, sensor: Sensor = Sensor.CAMERA
           ) -> UavStatus:
    return UavStatus(uav_id=uid, sensor=sensor, lifecycle=lifecycle, mode="OFFBOARD",
                     armed=armed, link_age_s=0.1)


def state(uid: int, pos: tuple[float, float, float]) -> UavState:
    return UavState(uav_id=uid, position=pos, velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=1.0)


def test_online_needs_liveliness_and_fresh_status() -> None:
    reg = FleetRegistry(status_timeout_s=3.0)
    reg.on_alive(1, True, now=0.0)
    assert reg.online(0.0) == []  # no status, no state yet
    reg.on_status(status(1, Lifecycle.READY, False, Sensor.LIDAR), now=1.0)
    reg.on_state(state(1, (1.0, 2.0, 0.0)), now=1.0)
    (uav,) = reg.online(2.0)
    assert uav.sensor is Sensor.LIDAR and uav.position == (1.0, 2.0, 0.0)
    assert reg.online(4.5) == []  # status 3.5 s old
    reg.on_status(status(1, Lifecycle.READY, False, Sensor.LIDAR), now=5.0)
    reg.on_alive(1, False, now=5.0)
    assert reg.online(5.0) == []


def test_views_derive_mission_facts(plan_of_two: Plan) -> None:
    reg = FleetRegistry()
    for uid, lc, armed, pos in [(7, Lifecycle.IN_FORMATION, True, (6.0, 0.0, 10.5)),
                                (8, Lifecycle.LANDED, False, (0.0, 0.0, 0.0))]:
        reg.on_alive(uid, True, 0.0)
        reg.on_status(status(uid, lc, armed), 0.0)
        reg.on_state(state(uid, pos), 0.0)
    views = reg.views(0.5, plan_of_two, np.array([0.0, 0.0, 10.0]))
    assert views[7].at_altitude and not views[7].landed
    assert views[7].slot_error_m == pytest.approx(0.5)
    assert views[8].landed and not views[8].armed and not views[8].at_altitude
    assert views[8].slot_error_m == pytest.approx(np.linalg.norm([6.0, 0.0, 10.0]))

    # an anchored plan (the landing formation) is about its own fixed target: the slot
    # errors do not follow the estimate, nor need one
    anchored = plan_of_two.model_copy(update={"anchored": True, "target": (1.0, 0.0, 10.0)})
    for target_at in (np.array([30.0, 0.0, 10.0]), None):
        views = reg.views(0.5, anchored, target_at)
        assert views[7].slot_error_m == pytest.approx(np.hypot(1.0, 0.5))


@pytest.fixture
def plan_of_two() -> Plan:
    return Plan.model_validate({
        "plan_id": "p", "created_unix": 0.0, "variant": "t", "target": (0.0, 0.0, 10.0),
        "slots": [
            {"index": 0, "sensor": "camera", "offset": (6.0, 0.0, 0.0), "uav_id": 7},
            {"index": 1, "sensor": "camera", "offset": (-6.0, 0.0, 0.0), "uav_id": 8},
        ],
        "edges": [(0, 1)], "leader": 0,
        "figures": {"logdet_f": 0.0, "objective_j": 0.0, "gamma": 0.0,
                    "sinr_mean_db": 0.0, "sinr_min_db": 0.0, "sinr_floor_met": True},
    })


def test_each_uavs_loop_rate_is_its_states_a_second() -> None:
    """From the stamps: 50 a second, then a loop that ticks one fix in four; stamps that
    come again or out of order are not counted; nothing until half a window is heard."""
    reg = FleetRegistry()

    def feed(uid: int, stamps: list[float]) -> None:
        for t in stamps:
            reg.on_state(UavState(uav_id=uid, position=(0.0, 0.0, 0.0),
                                  velocity=(0.0, 0.0, 0.0), yaw=0.0, stamp=t), now=t)

    feed(1, [k * 0.02 for k in range(20)])
    assert reg.snapshot()[1].loop_hz is None  # 0.38 s heard
    feed(1, [k * 0.02 for k in range(20, 150)])
    assert reg.snapshot()[1].loop_hz == pytest.approx(50.0, rel=1e-6)
    feed(1, [2.98, 2.5, 2.98])  # again and older: not counted
    assert reg.snapshot()[1].loop_hz == pytest.approx(50.0, rel=1e-6)
    feed(1, [3.0 + k * 0.08 for k in range(1, 30)])  # one fix in four
    assert reg.snapshot()[1].loop_hz == pytest.approx(12.5, rel=1e-6)
    feed(2, [k * 0.02 for k in range(100)])
    assert reg.snapshot()[2].loop_hz == pytest.approx(50.0, rel=1e-6)  # each its own
