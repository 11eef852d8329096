"""Synthetic detection streams of a formation following a target (tests and benchmarks).

Not the simulator (``sim_bridge``'s sensor flies with the mock vehicles): a stream that
follows the fusion filter's own assumptions exactly, so that what the filter and the
Riccati prediction claim can be checked against it. The target moves with white
acceleration of density ``q`` (sampled exactly between consecutive instants); each UAV
sits at its offset from the *true* target and faces it; each sensor fires at its rate
and phase with probability ``p_d``, measures from its true pose with the spec's noise
(the planner's measurement functions), and reports a position perturbed by
``position_sigma_m`` per axis (white), as an aircraft reports its GPS fix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import (
    camera_measurement,
    camera_noise,
    facing_yaw,
    lidar_measurement,
    lidar_noise,
    wrap_angle,
)
from gcs.planning.settings import SensorSettings
from gcs.tracker import cv_process_noise, cv_transition
from gcs.tracking.riccati import SensorSchedule
from infoswarm.domain.detection import (
    CameraMeasurement,
    Detection,
    LidarMeasurement,
    SensorPose,
)
from infoswarm.domain.plan import Sensor

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """A stream: the detections in stamp order and the target's truth at sample times."""

    detections: list[Detection]
    sample_times: Array  # (k,) UNIX s, where the truth is given
    truth: Array  # (k, 6) state at sample_times


def simulate(
    offsets: Array,
    sensors: list[Sensor],
    *,
    duration_s: float,
    rng: np.random.Generator,
    schedule: SensorSchedule | None = None,
    sensor_settings: SensorSettings | None = None,
    accel_psd: float = 0.01,
    position_sigma_m: float = 0.0,
    phases_s: list[float] | None = None,
    start_unix: float = 1.0e9,
    start_state: Array | None = None,
    sample_hz: float = 10.0,
) -> Scenario:
    sched = schedule or SensorSchedule()
    ss = sensor_settings or SensorSettings()
    r = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    phases = phases_s or [0.0] * len(sensors)
    events: list[tuple[float, int, int]] = []  # (time, kind 0 sample / 1 sensor, sensor)
    for i, kind in enumerate(sensors):
        rate = sched.camera_hz if kind is Sensor.CAMERA else sched.lidar_hz
        n = int(np.floor((duration_s - phases[i]) * rate)) + 1
        events += [(start_unix + phases[i] + k / rate, 1, i) for k in range(n)]
    n_s = int(np.floor(duration_s * sample_hz)) + 1
    events += [(start_unix + k / sample_hz, 0, -1) for k in range(n_s)]
    events.sort()
    x = (np.array([0.0, 0.0, 0.0, 0.58, 0.0, 0.0]) if start_state is None
         else np.asarray(start_state, dtype=np.float64).copy())
    t_prev = start_unix
    dets: list[Detection] = []
    samples: list[float] = []
    truth: list[Array] = []
    q_cam, q_lid = camera_noise(ss.camera), lidar_noise(ss.lidar)
    l_cam, l_lid = np.linalg.cholesky(q_cam), np.linalg.cholesky(q_lid)
    for t, what, i in events:
        dt = t - t_prev
        if dt > 0:
            noise = np.linalg.cholesky(cv_process_noise(dt, accel_psd)) @ rng.standard_normal(6)
            x = cv_transition(dt) @ x + noise
            t_prev = t
        if what == 0:
            samples.append(t)
            truth.append(x.copy())
            continue
        if rng.random() >= sched.detection_probability:
            continue
        uav = x[:3] + r[i]
        yaw = float(facing_yaw(r[i][None])[0])
        tgt = x[:3][None]
        if sensors[i] is Sensor.CAMERA:
            z = camera_measurement(tgt, uav[None], np.array([yaw]), ss.camera)[0]
            z = z + l_cam @ rng.standard_normal(2)
            meas: CameraMeasurement | LidarMeasurement = CameraMeasurement(
                u_px=float(z[0]), v_px=float(z[1]), covariance=_m2(q_cam))
        else:
            z = lidar_measurement(tgt, uav[None], np.array([yaw]))[0]
            z = z + l_lid @ rng.standard_normal(3)
            meas = LidarMeasurement(range_m=float(z[0]), azimuth_rad=float(wrap_angle(z[1])),
                                    elevation_rad=float(z[2]), covariance=_m3(q_lid))
        reported = uav + position_sigma_m * rng.standard_normal(3)
        dets.append(Detection(
            uav_id=i, sensor=sensors[i], exposure_unix=t, measurement=meas,
            pose=SensorPose(position=(float(reported[0]), float(reported[1]),
                                      float(reported[2])),
                            yaw_rad=yaw, position_sigma_m=position_sigma_m),
        ))
    return Scenario(dets, np.array(samples), np.array(truth))


def _m2(a: Array) -> tuple[tuple[float, float], tuple[float, float]]:
    return ((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1])))


def _m3(a: Array) -> tuple[tuple[float, float, float], tuple[float, float, float],
                           tuple[float, float, float]]:
    return tuple(tuple(float(v) for v in row) for row in a)  # type: ignore[return-value]


def run(
    scenario: Scenario, tracker: object, delay_s: float = 0.0
) -> tuple[Array, Array, Array]:
    """Feed a tracker the scenario's detections (received ``delay_s`` after exposure) and
    sample its estimate at the sample times: returns (valid mask, position errors (k, 3),
    position covariances (k, 3, 3))."""
    from gcs.tracking.fusion import DetectionTracker

    assert isinstance(tracker, DetectionTracker)
    k = len(scenario.sample_times)
    ok = np.zeros(k, dtype=bool)
    err = np.zeros((k, 3))
    cov = np.zeros((k, 3, 3))
    j = 0
    dets = scenario.detections
    for n, t in enumerate(scenario.sample_times):
        while j < len(dets) and dets[j].exposure_unix <= t:
            tracker.add(dets[j], dets[j].exposure_unix + delay_s)
            j += 1
        tracker.advance(t)
        est = tracker.estimate(t)
        if est is not None:
            ok[n] = True
            err[n] = est.position - scenario.truth[n, :3]
            cov[n] = est.covariance[:3, :3]
    return ok, err, cov
