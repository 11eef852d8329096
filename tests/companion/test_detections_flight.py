"""The perception seam in flight: mock vehicles with simulated sensors, real companions, a
router and the ground's subscription on loopback. The target's truth goes over Zenoh to
the mock's sensors, their detections over UDP JSON to each companion, the companions'
detections over Zenoh to the ground. UAVs that face the target are heard, with plausible
measurements; a UAV that does not face it is not."""

from __future__ import annotations

import math
import time
from collections import defaultdict

import numpy as np

from companion.testing import (
    FleetFactory,
    Network,
    RunningCompanion,
    companion_settings,
    make_plan,
    still,
)
from gcs.planning.sensors import (
    camera_measurement,
    lidar_measurement,
    lidar_noise,
    wrap_angle,
)
from gcs.planning.settings import CameraSettings, LidarSettings
from infoswarm.domain.detection import Detection
from infoswarm.domain.plan import Sensor
from protocol.detection_rules import DetectionLimits, detection_check
from protocol.keys import SIM
from protocol.messages import AckResult, CommandKind, Lifecycle, TargetEstimate
from protocol.receive import Received
from protocol.testing import wait_for
from protocol.transport import Qos
from sim_bridge.mock import free_port_block
from sim_bridge.sensing.driver import Assignment, attach
from sim_bridge.sensing.settings import SensingSettings

TARGET = (5.0, -6.0, 3.0)
# UAV 0 (camera) 6 m west of the target, UAV 1 (LiDAR) 6 m north and 1 m up; UAV 2
# (camera) stays on its home pad, 10 m east of the origin, facing north: the target is
# 8 m behind it, within its range, outside its view
OFFSETS = [(-6.0, 0.0, 0.0), (0.0, 6.0, 1.0)]
SENSORS = [Sensor.CAMERA, Sensor.LIDAR, Sensor.CAMERA]


def test_uavs_facing_the_target_are_heard_and_one_facing_away_is_not(
    network: Network, fleets: FleetFactory, companions: list[RunningCompanion]
) -> None:
    fleet = fleets(3)
    ground = network.ground()
    limits = DetectionLimits.from_sensors(CameraSettings(), LidarSettings())
    heard: dict[int, list[Received[Detection]]] = defaultdict(list)
    rules = ground.transport.rules(Detection, "ground detections", check=detection_check(limits))
    sub = ground.transport.subscribe(ground.transport.keys.all_detections, Detection,
                                     lambda r: heard[r.body.uav_id].append(r), rules=rules)
    sim = network.client(SIM)
    truth_pub = sim.publisher(sim.keys.sim_truth, TargetEstimate, Qos.CONTROL)
    base = free_port_block(len(SENSORS))
    ports = [base + i for i in range(len(SENSORS))]
    driver, feed = attach(fleet, [Assignment(i, s, ports[i]) for i, s in enumerate(SENSORS)],
                          SensingSettings(), sim)
    try:
        for i, s in enumerate(SENSORS):
            settings = companion_settings(
                i, fleet.base_port + i, network, sensor=s.value,
                detections={"enabled": True, "udp_port": ports[i]})
            companions.append(RunningCompanion(settings, network))
        plan = make_plan(list(OFFSETS), [0, 1])
        slots = tuple(slot.model_copy(update={"sensor": SENSORS[slot.index]})
                      for slot in plan.slots)
        ground.set_plan(plan.model_copy(update={"slots": slots}))
        ground.feed_target(still(TARGET))

        def publish_truth() -> None:
            truth_pub.put(TargetEstimate(position=TARGET, velocity=(0.0, 0.0, 0.0),
                                         stamp=time.time()))

        for uav in (0, 1):
            wait_for(lambda u=uav: (s := ground.status(u)) is not None  # type: ignore[misc]
                     and s.lifecycle is Lifecycle.READY, 20, every=publish_truth)
            assert ground.command(CommandKind.ARM, uav).result is AckResult.ACCEPTED
            wait_for(lambda u=uav: (s := ground.status(u)) is not None  # type: ignore[misc]
                     and s.lifecycle is Lifecycle.ARMED, 10, every=publish_truth)
            ack = ground.command(CommandKind.START_FORMATION, uav, plan_id="p1", timeout=10)
            assert ack.result is AckResult.ACCEPTED, ack
        # in their slots, both see the target: wait for 3 s worth of each one's detections
        wait_for(lambda: len(heard[0]) >= 90 and len(heard[1]) >= 30, 120, every=publish_truth,
                 poll_s=0.05)
        heard_at = time.monotonic()
        wait_for(lambda: time.monotonic() - heard_at > 1.0, 5, every=publish_truth, poll_s=0.05)
    finally:
        with fleet.lock:
            fleet.step_hooks.clear()
        feed.close()
        driver.close()
        sub.close()
        truth_pub.close()

    assert not heard[2], "UAV 2 faces away from the target: it must see nothing"
    sensor2 = driver.sensor(2)
    assert sensor2 is not None and sensor2.counts["exposures"] > 30
    assert sensor2.counts["in_view"] == 0
    status2 = wait_for(lambda: ground.status(2), 5)
    assert "detections.published" not in status2.counters

    cam, lidar = CameraSettings(), LidarSettings()
    target = np.array([TARGET])
    for uav in (0, 1):
        got = heard[uav]
        assert all(r.header.sender == f"uav/{uav}" for r in got)
        assert all(r.body.sensor is SENSORS[uav] for r in got)
        # the last 2 s, in the slot: each measurement agrees with the model evaluated at
        # the pose the detection states (the companion's pose at its exposure)
        late = [r.body for r in got if r.body.exposure_unix > got[-1].body.exposure_unix - 2.0]
        residuals = []
        for d in late:
            pos = np.array([d.pose.position])
            yaw = np.array([d.pose.yaw_rad])
            if d.sensor is Sensor.CAMERA:
                z = camera_measurement(target, pos, yaw, cam)[0]
                residuals.append((d.measurement.vector() - z) / math.sqrt(cam.noise_u_px2))
            else:
                z = lidar_measurement(target, pos, yaw)[0]
                r = d.measurement.vector() - z
                r[1] = float(wrap_angle(np.array(r[1])))
                residuals.append(r / np.sqrt(np.diag(lidar_noise(lidar))))
        res = np.abs(np.array(residuals))
        # whitened residuals: the sensor's noise (|N(0,1)| has median 0.67) plus the pose's
        # own error, interpolated from 50 Hz telemetry (positions in 1e-7 deg, ~1 cm: 2 px
        # of a camera at 6 m; the heading of the same fix, 0.01 deg)
        assert np.all(np.median(res, axis=0) < 1.5), (uav, np.median(res, axis=0))
        assert float(res.max()) < 6.0, (uav, res.max(axis=0))
        assert 0.5 < float(np.mean(res**2)) < 2.5, (uav, np.mean(res**2, axis=0))
        rate = len(late) / 2.0
        expected = 30.0 if uav == 0 else 10.0
        # p_d 0.95; a mock loop starved by a loaded machine skips frames (never makes them up)
        assert 0.4 * expected < rate < 1.2 * expected, (uav, rate)
    for i in range(3):
        s = ground.status(i)
        assert s is not None
        # a companion starved by a loaded machine may see a telemetry gap (pose_gap) or
        # take a measurement late (stale): rare, counted, never published
        dropped = sum(v for k, v in s.counters.items() if k.startswith("detections.dropped."))
        assert dropped <= 0.05 * s.counters.get("detections.published", 0), (i, s.counters)
        assert not any(k.endswith(("malformed", "implausible", "oversized", "wrong_sensor"))
                       for k in s.counters), (i, s.counters)
    assert rules.dropped_total == 0

