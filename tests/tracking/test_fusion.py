"""The fusion filter's behaviour: against a batch solution, reorder, late, gate, start, loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom, chi2

from gcs.planning.sensors import camera_jacobian, camera_measurement, facing_yaw
from gcs.planning.settings import CameraSettings
from gcs.tracker import TargetTracker, cv_transition
from gcs.tracking import DetectionTracker, FusionSettings, position_nees
from gcs.tracking.fusion import NO_TRACK, FilterState, Fuser, Outcome
from gcs.tracking.synthetic import simulate
from infoswarm.domain.detection import CameraMeasurement, Detection, SensorPose
from infoswarm.domain.plan import Sensor

from .conftest import SIX, SIX_KINDS, ring

CAM = CameraSettings()


def test_is_a_target_tracker() -> None:
    tracker: TargetTracker = DetectionTracker()
    assert tracker.estimate(0.0) is None


def test_camera_only_equals_the_batch_solution() -> None:
    """Four cameras on a constant-velocity target (q -> 0): the EKF after 3 s equals the
    Gauss-Newton maximum a posteriori solution of the whole batch (state at the start, the
    same prior), propagated to the end: estimate within 1% of its sigma, covariance 1%."""
    q = 1e-9
    offsets = ring(4, radius=7.0, height=2.5)
    x_true0 = np.array([1.0, -2.0, 0.5, 0.4, -0.2, 0.05])
    scen = simulate(offsets, [Sensor.CAMERA] * 4, duration_s=3.0, rng=np.random.default_rng(11),
                    accel_psd=q, start_state=x_true0)
    t0 = scen.detections[0].exposure_unix
    rng = np.random.default_rng(12)
    p0 = np.diag([0.3**2] * 3 + [0.5**2] * 3)
    x0 = x_true0 + np.linalg.cholesky(p0) @ rng.standard_normal(6)
    fuser = Fuser(FusionSettings(accel_psd=q, gate_probability=0.999999), CAM)
    state = FilterState(x0, p0, t0, t0)
    for det in scen.detections:
        state, outcome = fuser.apply(state, det)
        assert outcome is Outcome.ACCEPTED
    # batch: minimise |x - x0|^2_P0^-1 + sum |z_k - h(p0 + v0 (t_k - t0))|^2_R^-1
    x = x0.copy()
    p0inv = np.linalg.inv(p0)
    for _ in range(20):
        info, grad = p0inv.copy(), -p0inv @ (x - x0)
        for det in scen.detections:
            dt = det.exposure_unix - t0
            pos = x[:3] + dt * x[3:]
            uav, yaw = np.array([det.pose.position]), np.array([det.pose.yaw_rad])
            j = camera_jacobian(pos[None], uav, yaw, CAM)[0]
            h = np.hstack([j, dt * j])
            rinv = np.linalg.inv(det.measurement.noise())
            nu = det.measurement.vector() - camera_measurement(pos[None], uav, yaw, CAM)[0]
            info += h.T @ rinv @ h
            grad += h.T @ rinv @ nu
        step = np.linalg.solve(info, grad)
        x = x + step
        if np.max(np.abs(step)) < 1e-12:
            break
    f = cv_transition(state.stamp - t0)
    xb, pb = f @ x, f @ np.linalg.inv(info) @ f.T
    assert state.x is not None and state.p is not None
    sd = np.sqrt(np.diag(pb))
    assert np.max(np.abs(state.x - xb) / sd) < 0.01
    np.testing.assert_allclose(np.sqrt(np.diag(state.p)), sd, rtol=0.01)
    assert len(scen.detections) > 300


def _feed(tracker: DetectionTracker, dets: list[Detection], delays: np.ndarray,
          read: bool = False) -> None:
    order = np.argsort([d.exposure_unix + dl for d, dl in zip(dets, delays, strict=True)],
                       kind="stable")
    for i in order:
        tracker.add(dets[i], dets[i].exposure_unix + delays[i])
        if read:  # an estimate between arrivals settles the snapshots that later ones undo
            tracker.estimate(dets[i].exposure_unix + delays[i])


@pytest.mark.parametrize("read", [False, True])
def test_out_of_order_within_the_window_equals_in_order(read: bool) -> None:
    scen = simulate(SIX, SIX_KINDS, duration_s=4.0, rng=np.random.default_rng(5))
    dets = scen.detections
    rng = np.random.default_rng(6)
    in_order, shuffled = DetectionTracker(), DetectionTracker()
    _feed(in_order, dets, np.zeros(len(dets)))
    _feed(shuffled, dets, rng.uniform(0.0, 0.19, len(dets)), read)  # within the 0.2 s window
    t = dets[-1].exposure_unix + 0.05
    for tr in (in_order, shuffled):
        tr.advance(t)
    a, b = in_order.estimate(t), shuffled.estimate(t)
    assert a is not None and b is not None
    np.testing.assert_allclose(b.position, a.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.velocity, a.velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-9, atol=1e-15)
    assert shuffled.counters.reordered > 100 and shuffled.counters.late == 0
    assert in_order.counters.reordered == 0
    # and once everything is committed, the committed state is the same too
    for tr in (in_order, shuffled):
        tr.advance(t + 1.0)
    a, b = in_order.estimate(t + 1.0), shuffled.estimate(t + 1.0)
    assert a is not None and b is not None
    np.testing.assert_allclose(b.position, a.position, rtol=0, atol=1e-9)
    assert shuffled.counters.accepted == in_order.counters.accepted > 0


def test_later_than_the_window_is_dropped_and_counted() -> None:
    scen = simulate(SIX, SIX_KINDS, duration_s=2.0, rng=np.random.default_rng(8))
    dets = scen.detections
    tr = DetectionTracker()
    late = dets[len(dets) // 2]
    rest = [d for d in dets if d is not late]
    _feed(tr, rest, np.zeros(len(rest)))
    t = dets[-1].exposure_unix
    before = tr.estimate(t)
    assert tr.add(late, t) is False  # 1 s late, the window is 0.2 s
    after = tr.estimate(t)
    assert before is not None and after is not None
    np.testing.assert_array_equal(before.position, after.position)
    assert tr.counters.late == 1


def test_gate_passes_true_detections_at_its_probability() -> None:
    """A consistent filter's true detections fall outside the 99.7% gate 0.3% of the time:
    the count over seeded runs lies inside its binomial 99.9% interval."""
    passed = gated = 0
    for seed in range(3):
        scen = simulate(SIX, SIX_KINDS, duration_s=20.0, rng=np.random.default_rng(100 + seed))
        fuser = Fuser(FusionSettings(), CAM)
        state = NO_TRACK
        for det in scen.detections:
            state, outcome = fuser.apply(state, det)
            if det.exposure_unix - scen.detections[0].exposure_unix < 2.0:
                continue  # converging from the start
            passed += outcome is Outcome.ACCEPTED
            gated += outcome is Outcome.GATED
    n = passed + gated
    lo, hi = binom.ppf([0.0005, 0.9995], n, 0.003)
    assert n > 8000
    assert lo <= gated <= hi, (gated, n, lo, hi)


def test_gate_rejects_clutter() -> None:
    """Clutter uniform over the image: accepted only inside the gate's ellipse, whose area
    is pi chi2_2(0.997) sqrt(det S) of 1280 x 720 px; counted as gated, and the track's
    error stays as without it."""
    rng = np.random.default_rng(21)
    scen = simulate(SIX, SIX_KINDS, duration_s=10.0, rng=np.random.default_rng(20))
    fuser = Fuser(FusionSettings(), CAM)
    state = NO_TRACK
    clutter_in = clutter_n = 0
    s_det = []
    for det in scen.detections:
        if det.sensor is Sensor.CAMERA and state.x is not None:
            fake = det.model_copy(update={"measurement": CameraMeasurement(
                u_px=float(rng.uniform(0, 1280)), v_px=float(rng.uniform(0, 720)),
                covariance=((6.0, 0.0), (0.0, 6.0)))})
            st, out = fuser.apply(state, fake)
            clutter_n += 1
            clutter_in += out is Outcome.ACCEPTED
            state = st
            s_det.append(36.0)
        state, _ = fuser.apply(state, det)
    area = math.pi * chi2.ppf(0.997, 2) * math.sqrt(max(s_det)) * 1.2  # S a little over R
    p_in = area / (1280 * 720)
    assert clutter_n > 1000
    assert clutter_in <= binom.ppf(0.9995, clutter_n, p_in)
    assert state.x is not None
    assert np.linalg.norm(state.x[:3] - scen.truth[-1, :3]) < 0.05


def test_start_from_a_lidar_fix_is_consistent() -> None:
    """The start's covariance J^-1 R J^-T describes its error: mean NEES over 400 starts
    inside the chi-square 99% interval."""
    fuser = Fuser(FusionSettings(), CAM)
    nees = []
    for seed in range(400):
        scen = simulate(SIX[5:], [Sensor.LIDAR], duration_s=0.0, rng=np.random.default_rng(seed),
                        schedule=None)
        if not scen.detections:
            continue
        state, outcome = fuser.apply(NO_TRACK, scen.detections[0])
        assert outcome is Outcome.STARTED and state.x is not None and state.p is not None
        nees.append(position_nees(state.x[:3] - scen.truth[0, :3], state.p))
        np.testing.assert_array_equal(state.x[3:], 0.0)
    n = len(nees)
    lo, hi = chi2.ppf([0.005, 0.995], 3 * n) / n
    assert n > 300 and lo <= np.mean(nees) <= hi


def _bearing(uav_id: int, offset: np.ndarray, t: float, target: np.ndarray,
             rng: np.random.Generator) -> Detection:
    pos = target + offset
    yaw = float(facing_yaw(offset[None])[0])
    uv = camera_measurement(target[None], pos[None], np.array([yaw]), CAM)[0]
    uv = uv + math.sqrt(6.0) * rng.standard_normal(2)
    return Detection(uav_id=uav_id, sensor=Sensor.CAMERA, exposure_unix=t,
                     measurement=CameraMeasurement(u_px=float(uv[0]), v_px=float(uv[1]),
                                                   covariance=((6.0, 0.0), (0.0, 6.0))),
                     pose=SensorPose(position=tuple(float(c) for c in pos), yaw_rad=yaw))


def test_start_from_two_camera_bearings_is_consistent() -> None:
    fuser = Fuser(FusionSettings(), CAM)
    target = np.array([3.0, -1.0, 0.5])
    a_off, b_off = np.array([6.0, 0.0, 2.0]), np.array([0.0, 7.0, 1.0])
    nees = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        s1, o1 = fuser.apply(NO_TRACK, _bearing(1, a_off, 10.0, target, rng))
        assert o1 is Outcome.HELD and s1.x is None
        s2, o2 = fuser.apply(s1, _bearing(2, b_off, 10.0, target, rng))
        assert o2 is Outcome.STARTED and s2.x is not None and s2.p is not None
        nees.append(position_nees(s2.x[:3] - target, s2.p))
    n = len(nees)
    lo, hi = chi2.ppf([0.005, 0.995], 3 * n) / n
    assert lo <= np.mean(nees) <= hi


def test_camera_bearings_that_cannot_triangulate_wait() -> None:
    fuser = Fuser(FusionSettings(), CAM)
    target, rng = np.zeros(3), np.random.default_rng(0)
    off = np.array([6.0, 0.0, 2.0])
    near = np.array([6.0 * math.cos(0.08), 6.0 * math.sin(0.08), 2.0])  # rays ~5 deg apart
    cases = [
        (_bearing(1, off, 1.0, target, rng), _bearing(1, off, 1.03, target, rng)),  # one UAV
        (_bearing(1, off, 1.0, target, rng), _bearing(2, near, 1.0, target, rng)),  # narrow
        (_bearing(1, off, 1.0, target, rng),
         _bearing(2, np.array([0.0, 6.0, 2.0]), 1.5, target, rng)),  # too far apart in time
    ]
    for a, b in cases:
        s, _ = fuser.apply(NO_TRACK, a)
        s, out = fuser.apply(s, b)
        assert out is Outcome.HELD and s.x is None


def test_track_is_lost_after_the_silence_and_restarts() -> None:
    scen = simulate(SIX, SIX_KINDS, duration_s=3.0, rng=np.random.default_rng(9))
    tr = DetectionTracker()
    _feed(tr, scen.detections, np.zeros(len(scen.detections)))
    t_last = scen.detections[-1].exposure_unix
    tr.advance(t_last + 1.9)
    assert tr.live and tr.estimate(t_last + 1.9) is not None
    assert tr.counters.lost == 0
    tr.advance(t_last + 2.1)
    assert not tr.live and tr.estimate(t_last + 2.1) is None
    assert tr.counters.lost == 1 and tr.counters.started == 1
    later = simulate(SIX, SIX_KINDS, duration_s=1.0, rng=np.random.default_rng(10),
                     start_unix=t_last + 5.0)
    _feed(tr, later.detections, np.zeros(len(later.detections)))
    assert tr.live and tr.counters.started == 2
    est = tr.estimate(later.detections[-1].exposure_unix)
    assert est is not None
    assert np.linalg.norm(est.position - later.truth[-1, :3]) < 0.1


def test_clutter_only_never_keeps_a_track_alive() -> None:
    """Gated detections are not accepted ones: a track fed only outliers is lost."""
    scen = simulate(SIX, SIX_KINDS, duration_s=1.0, rng=np.random.default_rng(4))
    tr = DetectionTracker()
    _feed(tr, scen.detections, np.zeros(len(scen.detections)))
    t = scen.detections[-1].exposure_unix
    cam = next(d for d in scen.detections if d.sensor is Sensor.CAMERA)
    for k in range(1, 100):
        junk = cam.model_copy(update={
            "exposure_unix": t + 0.03 * k,
            "measurement": CameraMeasurement(u_px=5.0, v_px=5.0,
                                             covariance=((6.0, 0.0), (0.0, 6.0)))})
        tr.add(junk, t + 0.03 * k)
    c = tr.counters
    assert c.gated >= 60  # ~2 s of junk at 33 Hz gated, then lost
    assert not tr.live and c.lost == 1 and c.started == 1  # one UAV's junk cannot restart it
    assert c.held > 20


@pytest.mark.parametrize("bad", [-1.0])
def test_settings_name_the_field(bad: float) -> None:
    with pytest.raises(ValueError, match="reorder_window_s"):
        FusionSettings(reorder_window_s=bad)
