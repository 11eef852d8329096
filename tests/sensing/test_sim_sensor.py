"""The simulated sensor against its model: noise statistics, field-of-view edges, detection
probability and clutter rates within their binomial and Poisson bounds, the exposure clock."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from gcs.planning.sensors import camera_noise, lidar_noise
from gcs.planning.settings import CameraSettings, LidarSettings
from infoswarm.domain.detection import CameraMeasurement, LidarMeasurement
from infoswarm.domain.plan import Sensor
from sim_bridge.sensing.model import (
    ExposureClock,
    SimulatedSensor,
    SimulatedSensorSettings,
    true_measurement,
)

CAM, LIDAR = CameraSettings(), LidarSettings()
UAV = np.array([3.0, -2.0, 10.0])
YAW = 0.7


def sensor(kind: Sensor, seed: int = 1, **settings: float) -> SimulatedSensor:
    s = SimulatedSensorSettings(**settings)  # type: ignore[arg-type]
    return SimulatedSensor(kind, s, CAM, LIDAR, np.random.default_rng(seed))


def ahead(distance: float, az: float = 0.0, el: float = 0.0) -> np.ndarray:
    """A point at this range, azimuth (from the yaw, ccw) and elevation from the UAV."""
    a = YAW + az
    return UAV + distance * np.array([math.cos(el) * math.cos(a), math.cos(el) * math.sin(a),
                                      math.sin(el)])


@pytest.mark.parametrize("kind", [Sensor.CAMERA, Sensor.LIDAR])
def test_residuals_match_the_noise_model(kind: Sensor) -> None:
    """Mean zero, covariance Q, and NEES chi-square with n * dim degrees of freedom."""
    s = sensor(kind, detection_probability=1.0)
    target = ahead(9.0, az=0.1, el=-0.05)
    truth = true_measurement(kind, target, UAV, YAW, CAM, LIDAR)
    assert truth is not None
    n = 4000
    z = np.array([s.expose(target, UAV, YAW)[0].vector() for _ in range(n)])
    r = z - truth
    q = camera_noise(CAM) if kind is Sensor.CAMERA else lidar_noise(LIDAR)
    sigma = np.sqrt(np.diag(q))
    assert np.all(np.abs(r.mean(axis=0)) < 4.5 * sigma / math.sqrt(n))
    # each variance: (n-1) s^2 / q ~ chi2(n-1)
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], n - 1) / (n - 1)
    ratio = np.var(r, axis=0, ddof=1) / np.diag(q)
    assert np.all((lo < ratio) & (ratio < hi)), ratio
    corr = np.corrcoef(r.T)[np.triu_indices(r.shape[1], 1)]
    assert np.all(np.abs(corr) < 4.5 / math.sqrt(n))  # Q is diagonal
    nees = float(np.einsum("ni,ij,nj->", r, np.linalg.inv(q), r))
    dof = n * r.shape[1]
    assert stats.chi2.ppf(1e-4, dof) < nees < stats.chi2.ppf(1 - 1e-4, dof)
    covariance = s.expose(target, UAV, YAW)[0].noise()
    np.testing.assert_array_equal(covariance, q)


@pytest.mark.parametrize("kind", [Sensor.CAMERA, Sensor.LIDAR])
def test_field_of_view_and_range_are_gated_exactly_at_their_edges(kind: Sensor) -> None:
    spec = CAM if kind is Sensor.CAMERA else LIDAR
    h, v, d = math.radians(spec.hfov_deg) / 2, math.radians(spec.vfov_deg) / 2, spec.range_max_m
    eps = 1e-7

    def seen(point: np.ndarray) -> bool:
        return true_measurement(kind, point, UAV, YAW, CAM, LIDAR) is not None

    assert seen(ahead(d * (1 - 1e-12))) and not seen(ahead(d * (1 + 1e-9)))
    assert not seen(ahead(5.0, az=math.pi)) and not seen(ahead(5.0, az=math.pi / 2))
    for sign in (-1, 1):
        if kind is Sensor.CAMERA:  # the edge of the image is tan(HFOV/2) off the axis in
            # the image plane; a point on the horizontal through the axis: el = 0
            assert seen(ahead(5.0, az=sign * h * (1 - eps)))
            assert not seen(ahead(5.0, az=sign * h * (1 + eps)))
            # vertical edge, on the vertical through the axis (az = 0)
            assert seen(ahead(5.0, el=sign * v * (1 - eps)))
            assert not seen(ahead(5.0, el=sign * v * (1 + eps)))
        else:
            assert seen(ahead(5.0, az=sign * h * (1 - eps), el=-sign * v * (1 - eps)))
            assert not seen(ahead(5.0, az=sign * h * (1 + eps)))
            assert not seen(ahead(5.0, el=sign * v * (1 + eps)))


def test_gating_agrees_with_an_independent_reading_of_the_fov() -> None:
    """Random points: in view iff the angles in the sensor's frame say so (computed here
    with rotation matrices, not with the sensor functions)."""
    rng = np.random.default_rng(5)
    c, s = math.cos(YAW), math.sin(YAW)
    world_to_body = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # x fwd, y left
    for _ in range(3000):
        p = UAV + rng.uniform(-18, 18, 3)
        fwd, left, up = world_to_body @ (p - UAV)
        dist = math.sqrt(fwd**2 + left**2 + up**2)
        cam = (fwd > 0 and abs(math.atan2(left, fwd)) <= math.radians(CAM.hfov_deg) / 2
               and abs(math.atan2(up, fwd)) <= math.radians(CAM.vfov_deg) / 2
               and dist <= CAM.range_max_m)
        lid = (abs(math.atan2(left, fwd)) <= math.radians(LIDAR.hfov_deg) / 2
               and abs(math.atan2(up, math.hypot(fwd, left))) <= math.radians(LIDAR.vfov_deg) / 2
               and dist <= LIDAR.range_max_m)
        assert (true_measurement(Sensor.CAMERA, p, UAV, YAW, CAM, LIDAR) is not None) == cam
        assert (true_measurement(Sensor.LIDAR, p, UAV, YAW, CAM, LIDAR) is not None) == lid


@pytest.mark.parametrize(("kind", "p"), [(Sensor.CAMERA, 0.95), (Sensor.LIDAR, 0.6)])
def test_detection_probability_within_binomial_bounds(kind: Sensor, p: float) -> None:
    s = sensor(kind, detection_probability=p)
    n = 5000
    target = ahead(8.0)
    hits = sum(len(s.expose(target, UAV, YAW)) for _ in range(n))
    lo, hi = stats.binom.ppf([1e-5, 1 - 1e-5], n, p)
    assert lo <= hits <= hi
    assert s.counts["detections"] == hits and s.counts["missed"] == n - hits
    outside = sensor(kind, detection_probability=1.0)
    assert all(not outside.expose(ahead(8.0, az=math.pi), UAV, YAW) for _ in range(100))


@pytest.mark.parametrize("kind", [Sensor.CAMERA, Sensor.LIDAR])
def test_clutter_rate_within_poisson_bounds_and_uniform_in_the_fov(kind: Sensor) -> None:
    rate = 4.0
    s = sensor(kind, clutter_rate_per_s=rate)
    hz = s.settings.rate_hz(kind)
    n = 3000  # exposures with no target: everything reported is clutter
    got = [m for _ in range(n) for m in s.expose(None, UAV, YAW)]
    mean = rate / hz * n
    lo, hi = stats.poisson.ppf([1e-5, 1 - 1e-5], mean)
    assert lo <= len(got) <= hi and s.counts["clutter"] == len(got)
    if kind is Sensor.CAMERA:
        assert all(isinstance(m, CameraMeasurement) for m in got)
        u = np.array([m.u_px for m in got]) / CAM.width_px
        v = np.array([m.v_px for m in got]) / CAM.height_px
        for x in (u, v):
            assert stats.kstest(x, "uniform").pvalue > 1e-4
    else:
        assert all(isinstance(m, LidarMeasurement) for m in got)
        r = np.array([m.range_m for m in got]) / LIDAR.range_max_m
        assert stats.kstest(r**3, "uniform").pvalue > 1e-4  # uniform in volume
        h = math.radians(LIDAR.hfov_deg) / 2
        az = np.array([m.azimuth_rad for m in got])
        assert stats.kstest((az + h) / (2 * h), "uniform").pvalue > 1e-4
        v = math.radians(LIDAR.vfov_deg) / 2
        el = np.sin([m.elevation_rad for m in got])
        assert stats.kstest((el + math.sin(v)) / (2 * math.sin(v)), "uniform").pvalue > 1e-4
    assert not sensor(kind).expose(None, UAV, YAW)  # default clutter 0


def test_draws_are_reproducible_from_the_seed() -> None:
    def run(seed: int) -> list[list[float]]:
        s = sensor(Sensor.LIDAR, seed=seed, clutter_rate_per_s=2.0)
        return [list(m.vector()) for _ in range(50) for m in s.expose(ahead(7.0), UAV, YAW)]

    assert run(3) == run(3) and run(3) != run(4)


def test_a_pixel_the_noise_pushes_off_the_image_is_not_reported() -> None:
    s = sensor(Sensor.CAMERA, detection_probability=1.0)
    edge = ahead(6.0, az=math.radians(CAM.hfov_deg) / 2 * (1 - 1e-9))
    got = [m for _ in range(400) for m in s.expose(edge, UAV, YAW)]
    assert all(0.0 <= m.vector()[0] <= CAM.width_px for m in got)  # type: ignore[union-attr]
    assert s.counts["lost_at_edge"] + len(got) == 400
    assert 120 < s.counts["lost_at_edge"] < 280  # about half: the noise is symmetric


def test_the_exposure_clock_keeps_its_rate_and_skips_a_stall() -> None:
    clock = ExposureClock(rate_hz=30.0, start=100.0)
    ticks = 100.0 + np.arange(0, 500) * 0.02  # 10 s at 50 Hz
    fired = [t for t in ticks if clock.due(float(t))]
    assert len(fired) == 300 and clock.skipped == 0
    gaps = np.round(np.diff(fired), 6)
    assert set(gaps) <= {0.02, 0.04}
    assert clock.due(120.0) and clock.skipped == 300  # 110.0 .. 119.97 skipped, 120.0 taken
    assert not clock.due(120.01) and clock.due(120.04)


def test_the_drivers_true_pose_is_the_geodetic_chain() -> None:
    """The precomputed rigid map equals NED -> geodetic -> ENU through pymap3d, as the
    mock's telemetry and the companion's frames take it, to a millimetre 1 km away."""
    import pymap3d

    from sim_bridge.mock import MockFleet
    from sim_bridge.sensing.driver import SensorDriver
    from sim_bridge.sensing.settings import SensingSettings

    fleet = MockFleet(count=3, base_port=0)
    try:
        settings = SensingSettings()
        driver = SensorDriver(fleet.vehicles, [], settings, lambda: None)
        o = settings.origin
        for v, ned in zip(fleet.vehicles, [(0.0, 0.0, 0.0), (30.0, -12.0, -8.0),
                                           (800.0, 600.0, -120.0)], strict=True):
            v.position = np.array(ned)
            got, _ = driver.true_pose(v)
            lat, lon, alt = pymap3d.ned2geodetic(*ned, v.home.lat, v.home.lon, v.home.alt)
            want = pymap3d.geodetic2enu(lat, lon, alt, o.lat_deg, o.lon_deg, o.alt_m)
            np.testing.assert_allclose(got, want, atol=1e-3)
        driver.close()
    finally:
        fleet.close()


def test_the_exposure_log_holds_each_exposures_true_pose(tmp_path: Path) -> None:
    """The diagnostic log: one line per exposure, the vehicle, the time the measurement was
    stamped with and the true pose it was measured from."""
    from sim_bridge.mock import MockFleet
    from sim_bridge.sensing.driver import Assignment, ExposureLog, SensorDriver
    from sim_bridge.sensing.settings import SensingSettings

    fleet = MockFleet(count=2, base_port=0)
    try:
        clock = [1000.0]
        log = ExposureLog(tmp_path / "exposures.csv")
        driver = SensorDriver(fleet.vehicles, [Assignment(0, Sensor.CAMERA, 9),
                                               Assignment(1, Sensor.LIDAR, 9)],
                              SensingSettings(), lambda: None, wall=lambda: clock[0],
                              host="127.0.0.1", exposures=log)
        fleet.vehicles[1].position = np.array([4.0, -3.0, -10.0])
        fleet.vehicles[1].yaw = 2.5
        poses = {i: driver.true_pose(v) for i, v in enumerate(fleet.vehicles)}
        for k in range(31):  # 1 s at 30 Hz: the camera exposes 31 times, the LiDAR 11
            clock[0] = 1000.0 + k / 30.0
            driver.tick()
        driver.close()
        rows = np.loadtxt(log.path, delimiter=",", skiprows=1)
        assert log.path.read_text().splitlines()[0] == ExposureLog.HEADER
        assert log.written == len(rows) == 31 + 11
        for vehicle, count in ((0, 31), (1, 11)):
            mine = rows[rows[:, 1] == vehicle]
            assert len(mine) == count
            position, yaw = poses[vehicle]
            np.testing.assert_allclose(mine[:, 2:5], np.tile(position, (count, 1)), atol=1e-4)
            np.testing.assert_allclose(mine[:, 5], yaw, atol=1e-6)
        np.testing.assert_allclose(rows[rows[:, 1] == 0, 0], 1000.0 + np.arange(31) / 30.0,
                                   atol=1e-6)
    finally:
        fleet.close()
