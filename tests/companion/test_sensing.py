"""The companion's sensor seam: the UDP detector interface, the pose history, the publisher."""

from __future__ import annotations

import json
import math
import socket
import sys
import time
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.frames import GeodeticOrigin, yaw_ned_to_enu
from companion.inputs import own_state
from companion.link.base import FlightMode, GeodeticFix, LandedState, Telemetry
from companion.sensing.pose import Pose, PoseHistory, PoseMiss
from companion.sensing.publisher import DetectionPublisher
from companion.sensing.source import SensedMeasurement, UdpDetectionSource
from infoswarm.domain.detection import CameraMeasurement, Detection, LidarMeasurement
from infoswarm.domain.plan import Sensor
from protocol.detection_rules import DetectionLimits, measurement_problem
from protocol.testing import wait_for

LIMITS = DetectionLimits()
T0 = 1_765_000_000.0
CAM_COV = [[6.0, 0.0], [0.0, 6.0]]
LIDAR_COV = [[0.1, 0.0, 0.0], [0.0, 6e-6, 0.0], [0.0, 0.0, 4.6e-6]]


def camera_datagram(t: float = T0, u: float = 600.0, v: float = 300.0) -> dict[str, Any]:
    return {"v": 1, "exposure_unix": t,
            "measurement": {"kind": "camera", "u_px": u, "v_px": v, "covariance": CAM_COV}}


def lidar_datagram(t: float = T0, r: float = 8.0) -> dict[str, Any]:
    return {"v": 1, "exposure_unix": t,
            "measurement": {"kind": "lidar", "range_m": r, "azimuth_rad": 0.1,
                            "elevation_rad": -0.05, "covariance": LIDAR_COV}}


# ---- the pose history ------------------------------------------------------------------

def circle(t: float) -> tuple[tuple[float, float, float], float]:
    """A UAV on a 10 m circle at 0.5 rad/s, facing along its path, climbing 1 m/s."""
    a = 0.5 * t
    return (10 * math.cos(a), 10 * math.sin(a), 5.0 + t), a + math.pi / 2


def test_interpolated_pose_follows_a_known_trajectory_within_the_chord_error() -> None:
    rng = np.random.default_rng(2)
    h = PoseHistory(span_s=100.0, max_gap_s=0.2)
    t = 0.0
    while t < 30.0:  # 50 Hz with jitter, as fixes arrive
        p, yaw = circle(t)
        h.add(t, p, yaw)
        t += 0.02 + rng.uniform(-0.004, 0.004)
    worst_p = worst_yaw = 0.0
    for q in rng.uniform(0.1, 29.9, 2000):
        pose = h.at(float(q))
        assert isinstance(pose, Pose)
        p, yaw = circle(float(q))
        worst_p = max(worst_p, math.dist(pose.position, p))
        worst_yaw = max(worst_yaw, abs((pose.yaw - yaw + math.pi) % (2 * math.pi) - math.pi))
    chord = 10 * 0.5**2 * 0.024**2 / 8  # R w^2 dt^2 / 8 for the longest step
    assert worst_p <= chord * 1.01 + 1e-12
    assert worst_yaw < 1e-9  # the yaw is linear in time: exact, across every wrap at pi


def test_yaw_interpolates_along_the_shorter_arc() -> None:
    h = PoseHistory()
    h.add(0.0, (0.0, 0.0, 0.0), math.pi - 0.1)
    h.add(0.02, (0.0, 0.0, 0.0), -math.pi + 0.1)
    pose = h.at(0.01)
    assert isinstance(pose, Pose)
    assert abs(abs(pose.yaw) - math.pi) < 1e-12


def test_the_history_refuses_what_it_cannot_know() -> None:
    h = PoseHistory(span_s=1.0, max_gap_s=0.2)
    assert h.at(0.0) is PoseMiss.NOT_YET
    for i in range(101):
        h.add(i * 0.02, (float(i), 0.0, 0.0), 0.0)
    h.add(2.5, (0.0, 0.0, 0.0), 0.0)  # after a 0.5 s telemetry gap
    assert h.at(0.9) is PoseMiss.TOO_OLD  # 1 s of history kept, the newest is 2.5 s
    assert h.at(2.6) is PoseMiss.NOT_YET
    assert h.at(2.2) is PoseMiss.GAP
    assert isinstance(h.at(2.5), Pose) and isinstance(h.at(1.71), Pose)
    h.add(2.5, (9.0, 9.0, 9.0), 1.0)  # the same fix on the next tick: ignored
    pose = h.at(2.5)
    assert isinstance(pose, Pose) and pose.position == (0.0, 0.0, 0.0)


# ---- the UDP source --------------------------------------------------------------------

@pytest.fixture
def source() -> Iterator[UdpDetectionSource]:
    s = UdpDetectionSource(0, LIMITS, max_datagram_bytes=1024)
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def sender() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        yield s
    finally:
        s.close()


def send_all(sock: socket.socket, port: int, payloads: list[bytes]) -> None:
    for p in payloads:
        sock.sendto(p, ("127.0.0.1", port))


def drain(src: UdpDetectionSource, expected: int) -> list[SensedMeasurement]:
    got: list[SensedMeasurement] = []

    def all_in() -> bool:
        got.extend(src.poll())
        return src.received >= expected

    wait_for(all_in, timeout=10.0)
    return got


def test_valid_datagrams_come_out_in_order_and_bad_ones_are_counted(
    source: UdpDetectionSource, sender: socket.socket,
) -> None:
    good = [camera_datagram(u=100.0 + i) for i in range(5)] + [lidar_datagram()]
    bad = [b"", b"{", b"\xff" * 40, json.dumps(camera_datagram(u=2000.0)).encode(),
           json.dumps(lidar_datagram(r=99.0)).encode(),
           json.dumps({**camera_datagram(), "v": 2}).encode(),
           json.dumps({**camera_datagram(), "extra": 1}).encode(),
           json.dumps(camera_datagram()).replace("600.0", "NaN").encode(),
           b" " * 2000]
    payloads = [json.dumps(d).encode() for d in good] + bad
    send_all(sender, source.port, payloads)
    got = drain(source, len(payloads))
    assert [m.measurement.vector()[0] for m in got] == [100.0, 101.0, 102.0, 103.0, 104.0, 8.0]
    assert dict(source.dropped()) == {"malformed": 6, "implausible": 2, "oversized": 1}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIOCGSTAMP is Linux's")
@pytest.mark.usefixtures("stamping")  # on before the first datagram (companion.testing)
def test_a_datagram_that_waited_longer_than_its_use_is_dropped_unread(
    sender: socket.socket,
) -> None:
    """By the kernel's arrival stamp: what sat in the socket over ``max_wait_s`` is counted
    ``stale_unread`` and never decoded (a malformed one is not counted malformed); what came
    since is read as ever."""
    src = UdpDetectionSource(0, LIMITS, max_wait_s=0.5)  # long: the test may be starved too
    try:
        send_all(sender, src.port, [json.dumps(camera_datagram(u=100.0)).encode(), b"{"])
        time.sleep(0.7)  # a companion that fell behind (under arrival.MAX_WAIT_S)
        send_all(sender, src.port, [json.dumps(camera_datagram(u=101.0)).encode(), b"{"])
        got = drain(src, 4)
        assert [m.measurement.vector()[0] for m in got] == [101.0]
        assert dict(src.dropped()) == {"stale_unread": 2, "malformed": 1}
    finally:
        src.close()


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(
    st.binary(max_size=300),
    st.builds(lambda d, edits: _mutate(json.dumps(d).encode(), edits),
              st.sampled_from([camera_datagram(), lidar_datagram()]),
              st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=4)),
), min_size=1, max_size=8))
def test_fuzzed_datagrams_never_publish_anything_implausible(
    source: UdpDetectionSource, sender: socket.socket, payloads: list[bytes],
) -> None:
    """Through the real socket and the publisher: whatever is published is a well-formed,
    plausible measurement of the UAV's own sensor with a pose; everything else is counted."""
    payloads = [*payloads, json.dumps(camera_datagram(u=1.5)).encode()]  # a genuine one, last
    published: list[Detection] = []
    pub = DetectionPublisher(2, Sensor.CAMERA, source, published.append)
    pub.tick(T0 - 0.01, (T0 - 0.01, (0.0, 0.0, 10.0), 0.0))
    before_received = source.received
    before_dropped = sum(source.dropped().values())
    send_all(sender, source.port, payloads)
    wait_for(lambda: source.received - before_received >= len(payloads) or None,
             every=lambda: pub.tick(T0 + 0.01, (T0 + 0.01, (0.0, 0.0, 10.0), 0.0)),
             timeout=10.0)
    for t in (0.02, 0.03):  # the fixes after every exposure arrived
        pub.tick(T0 + t, (T0 + t, (0.0, 0.0, 10.0), 0.0))
    assert published and published[-1].measurement.vector()[0] == 1.5
    for d in published:
        assert d.uav_id == 2 and d.sensor is Sensor.CAMERA
        assert measurement_problem(d.measurement, LIMITS) == ""
        assert Detection.model_validate_json(d.model_dump_json()) == d
    # every datagram is accounted for: dropped by the source, by the publisher, or published
    dropped_src = sum(source.dropped().values()) - before_dropped
    dropped_pub = sum(v for k, v in pub.counters().items()
                      if k.startswith("detections.dropped.")) - sum(source.dropped().values())
    assert dropped_src + dropped_pub + len(published) + pub.pending == len(payloads)


def _mutate(data: bytes, edits: list[tuple[int, int]]) -> bytes:
    b = bytearray(data)
    for pos, byte in edits:
        b[pos % len(b)] = byte
    return bytes(b)


# ---- the publisher ---------------------------------------------------------------------

class ListSource:
    """A detector's output handed over in-process (the publisher's other input side)."""

    def __init__(self) -> None:
        self.queue: list[SensedMeasurement] = []

    def poll(self) -> list[SensedMeasurement]:
        out, self.queue = self.queue, []
        return out

    def dropped(self) -> Mapping[str, int]:
        return {}

    def close(self) -> None:
        pass


def cam(t: float, u: float = 640.0) -> SensedMeasurement:
    return SensedMeasurement(t, CameraMeasurement(u_px=u, v_px=360.0,
                                                  covariance=((6.0, 0.0), (0.0, 6.0))))


def test_a_measurement_gets_the_pose_at_its_exposure_and_waits_for_it() -> None:
    src = ListSource()
    out: list[Detection] = []
    pub = DetectionPublisher(4, Sensor.CAMERA, src, out.append, position_sigma_m=0.3)
    pub.tick(T0, (T0, (0.0, 0.0, 10.0), 0.0))
    src.queue.append(cam(T0 + 0.015))  # newer than the newest fix: waits
    pub.tick(T0 + 0.016, None)
    assert out == [] and pub.pending == 1
    pub.tick(T0 + 0.021, (T0 + 0.02, (1.0, 2.0, 10.0), 0.4))
    assert len(out) == 1 and pub.pending == 0
    d = out[0]
    assert d.uav_id == 4 and d.exposure_unix == T0 + 0.015
    # UNIX seconds carry 0.24 us of resolution: w = 0.75 to 1e-5 over a 20 ms step
    np.testing.assert_allclose(d.pose.position, (0.75, 1.5, 10.0), atol=1e-4)
    assert d.pose.yaw_rad == pytest.approx(0.3, abs=1e-5) and d.pose.position_sigma_m == 0.3
    assert pub.counters() == {"detections.published": 1}


def test_what_the_publisher_refuses_is_counted_per_cause() -> None:
    src = ListSource()
    out: list[Detection] = []
    pub = DetectionPublisher(4, Sensor.CAMERA, src, out.append, max_age_s=0.5,
                             max_ahead_s=0.05, pose_wait_s=0.25, pose_history_s=2.0)
    for i in range(101):
        pub.tick(T0 + 0.02 * i, (T0 + 0.02 * i, (0.0, 0.0, 10.0), 0.0))
    now = T0 + 2.0
    src.queue += [
        SensedMeasurement(now - 0.1, LidarMeasurement(
            range_m=5.0, azimuth_rad=0.0, elevation_rad=0.0,
            covariance=((0.1, 0, 0), (0, 1e-5, 0), (0, 0, 1e-5)))),  # a camera UAV
        cam(now + 0.06), cam(now - 0.51), cam(now - 0.1), cam(now + 0.01),
    ]
    pub.tick(now, None)
    assert len(out) == 1 and pub.pending == 1  # the one just ahead of the last fix waits
    pub.tick(now + 0.3, None)  # no fix came for it within pose_wait_s
    assert pub.counters() == {
        "detections.published": 1, "detections.dropped.wrong_sensor": 1,
        "detections.dropped.future": 1, "detections.dropped.stale": 1,
        "detections.dropped.pose_not_yet": 1,
    }


def test_exposures_in_this_computers_clock_are_published_in_mission_time() -> None:
    """A companion computer 2 s ahead of mission time (protocol.clocks): its detector's
    stamps are 2 s ahead too; what goes on the wire is in mission time, not dropped."""
    src = ListSource()
    out: list[Detection] = []
    pub = DetectionPublisher(4, Sensor.CAMERA, src, out.append, clock_offset=lambda: 2.0)
    pub.tick(T0, (T0, (0.0, 0.0, 10.0), 0.0))
    src.queue.append(cam(T0 + 2.0 + 0.01))  # local clock: mission time + 2 s
    pub.tick(T0 + 0.021, (T0 + 0.02, (1.0, 0.0, 10.0), 0.0))
    assert len(out) == 1 and out[0].exposure_unix == pytest.approx(T0 + 0.01)
    assert pub.counters() == {"detections.published": 1}


def test_every_fix_since_the_last_tick_enters_the_history() -> None:
    """A late loop sees three fixes at one tick, the heading wiggling between them: the
    pose at the middle one's instant is that fix, not the chord between its neighbours
    (and fixes already recorded at an earlier tick are not taken again)."""
    origin = GeodeticOrigin(47.397742, 8.545594, 488.0)
    now, wall = 100.0, T0 + 100.0  # monotonic and wall clock at the tick

    def fix(taken_at: float, north_m: float, heading_deg: float) -> GeodeticFix:
        return GeodeticFix(lat_deg=origin.lat_deg + north_m / 111_194.9, lon_deg=origin.lon_deg,
                           alt_m=origin.alt_m + 10.0, relative_alt_m=10.0,
                           velocity_ned=(1.0, 0.0, 0.0), heading_ned=math.radians(heading_deg),
                           received_at=now, taken_at=taken_at)

    fixes = (fix(now - 0.05, 0.00, 0.0), fix(now - 0.03, 0.02, 1.0), fix(now - 0.01, 0.04, 0.0))
    tel = Telemetry(system_id=1, heartbeat_at=now, heard_at=now, fix=fixes[-1], yaw_ned=0.0,
                    mode=FlightMode.OFFBOARD, custom_mode=0, armed=True,
                    landed=LandedState.IN_AIR, messages=3, bad_data=0, recent_fixes=fixes)
    own = own_state(tel, origin)
    assert own is not None
    pub = DetectionPublisher(4, Sensor.CAMERA, ListSource(), lambda d: None)
    pub.on_tick(wall, now, tel, own, origin)
    assert len(pub.history) == 3
    middle = pub.history.at(wall - 0.03)
    assert isinstance(middle, Pose)
    assert middle.yaw == pytest.approx(yaw_ned_to_enu(math.radians(1.0)), abs=1e-9)
    assert middle.position[1] == pytest.approx(0.02, abs=1e-3)  # north, ENU y
    pub.on_tick(wall + 0.02, now + 0.02, tel, own, origin)  # the same snapshot again
    assert len(pub.history) == 3
