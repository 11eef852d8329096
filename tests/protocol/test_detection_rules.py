"""Detections on the wire: the key, the body, and the plausibility rule (pure and on Zenoh)."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.planning.settings import CameraSettings, LidarSettings
from infoswarm.domain.detection import Detection
from protocol.detection_rules import SLACK_SIGMAS, DetectionLimits, detection_check
from protocol.encoding import encode
from protocol.keys import GCS, KeyKind, MissionKeys, ParsedKey, sender_allowed, uav_sender
from protocol.messages import BODY_OF_KIND, Envelope, Header
from protocol.receive import DropCause, Received, ReceiveRules, ReceiveSettings
from protocol.testing import LoopbackNet, wait_for
from protocol.transport import Qos

KEYS = MissionKeys("test")
NOW = 1_765_000_000.0
KEY = KEYS.detection(2)
BOOT = "0123456789abcdef"
LIMITS = DetectionLimits.from_sensors(CameraSettings(), LidarSettings())


class Clock:
    def __init__(self, now: float = NOW) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def camera_body(uav_id: int = 2, exposure: float = NOW - 0.05, u: float = 640.0,
                v: float = 360.0, cov: Any = ((6.0, 0.0), (0.0, 6.0))) -> dict[str, Any]:
    return {
        "uav_id": uav_id, "sensor": "camera", "exposure_unix": exposure,
        "measurement": {"kind": "camera", "u_px": u, "v_px": v, "covariance": cov},
        "pose": {"position": [1.0, 2.0, 10.0], "yaw_rad": 0.5, "position_sigma_m": 0.3},
    }


def lidar_body(uav_id: int = 2, exposure: float = NOW - 0.05, r: float = 10.0,
               az: float = 0.1, el: float = -0.1) -> dict[str, Any]:
    q = LidarSettings()
    deg2 = math.radians(1.0) ** 2
    cov = ((q.noise_range_m2, 0.0, 0.0), (0.0, q.noise_azimuth_deg2 * deg2, 0.0),
           (0.0, 0.0, q.noise_elevation_deg2 * deg2))
    return {
        "uav_id": uav_id, "sensor": "lidar", "exposure_unix": exposure,
        "measurement": {"kind": "lidar", "range_m": r, "azimuth_rad": az, "elevation_rad": el,
                        "covariance": cov},
        "pose": {"position": [1.0, 2.0, 10.0], "yaw_rad": 0.5},
    }


def message(body: dict[str, Any], seq: int = 0, stamp: float = NOW,
            sender: str = "uav/2") -> bytes:
    header = {"schema_version": 1, "sender": sender, "boot": BOOT, "seq": seq, "stamp": stamp}
    return json.dumps({"header": header, "body": body}).encode()


def rules(clock: Clock | None = None, limits: DetectionLimits = LIMITS) -> ReceiveRules[Detection]:
    return ReceiveRules(KEYS, Detection, ReceiveSettings(), clock=clock or Clock(),
                        check=detection_check(limits))


def only_drop(r: ReceiveRules[Detection]) -> DropCause:
    causes = [c for c, n in r.dropped.items() if n]
    assert len(causes) == 1 and r.dropped[causes[0]] == 1, r.dropped
    return causes[0]


def test_the_key_is_the_uavs_own() -> None:
    assert KEY == "swarm/test/uav/2/detection"
    assert KEYS.parse(KEY) == ParsedKey(KeyKind.DETECTION, 2)
    assert KEYS.all_detections == "swarm/test/uav/*/detection"
    assert BODY_OF_KIND[KeyKind.DETECTION] is Detection
    where = KEYS.parse(KEY)
    assert sender_allowed(where, "uav/2")
    for other in ("uav/3", GCS, "operator", "sim", "tracker"):
        assert not sender_allowed(where, other)


@pytest.mark.parametrize("body", [camera_body(), lidar_body()], ids=["camera", "lidar"])
def test_a_plausible_detection_is_accepted(body: dict[str, Any]) -> None:
    r = rules()
    got = r.accept(KEY, message(body))
    assert got is not None and got.body.uav_id == 2 and got.body.sensor.value == body["sensor"]
    assert r.dropped_total == 0


@pytest.mark.parametrize(
    ("payload", "cause"),
    [
        (message(camera_body(u=-0.5)), DropCause.IMPLAUSIBLE),
        (message(camera_body(u=1280.5)), DropCause.IMPLAUSIBLE),
        (message(camera_body(v=720.01)), DropCause.IMPLAUSIBLE),
        (message(lidar_body(r=LIMITS.lidar_range_max_m + 0.01)), DropCause.IMPLAUSIBLE),
        (message(lidar_body(az=LIMITS.lidar_azimuth_max_rad + 1e-6)), DropCause.IMPLAUSIBLE),
        (message(lidar_body(el=-LIMITS.lidar_elevation_max_rad - 1e-6)), DropCause.IMPLAUSIBLE),
        (message(lidar_body(r=0.0)), DropCause.INVALID),
        (message(camera_body(cov=((6.0, 7.0), (7.0, 6.0)))), DropCause.INVALID),  # not PD
        (message(camera_body(cov=((6.0, 1.0), (0.0, 6.0)))), DropCause.INVALID),  # asymmetric
        (message(camera_body(cov=((0.0, 0.0), (0.0, 6.0)))), DropCause.INVALID),  # singular
        (message(camera_body()).replace(b"640.0", b"NaN"), DropCause.INVALID),
        (message(camera_body()).replace(b'"sensor": "camera"', b'"sensor": "lidar"'),
         DropCause.INVALID),  # a LiDAR detection carrying a pixel
        (message(camera_body(exposure=NOW + 0.51), stamp=NOW + 0.51), DropCause.FUTURE),
        (message(camera_body(exposure=NOW + 0.3), stamp=NOW - 0.3), DropCause.FUTURE),
        (message(camera_body(exposure=NOW - 1.01)), DropCause.STALE),
        (message(camera_body(), stamp=NOW - 1.01), DropCause.STALE),  # the envelope's rule
        (message(camera_body(), sender="uav/3"), DropCause.WRONG_SENDER),
        (message(camera_body(), sender="gcs"), DropCause.WRONG_SENDER),
        (message(camera_body(uav_id=3)), DropCause.WRONG_SENDER),
    ],
)
def test_each_cause_is_dropped_and_counted(payload: bytes, cause: DropCause) -> None:
    r = rules()
    assert r.accept(KEY, payload) is None
    assert only_drop(r) is cause
    assert r.accepted == 0


def test_limits_are_inclusive_at_the_edges_and_come_from_the_sensors() -> None:
    lidar = LidarSettings(range_max_m=20.0, hfov_deg=60.0, noise_range_m2=0.04)
    limits = DetectionLimits.from_sensors(CameraSettings(width_px=640, height_px=480), lidar)
    assert limits.lidar_range_max_m == pytest.approx(20.0 + SLACK_SIGMAS * 0.2)
    assert limits.lidar_azimuth_max_rad == pytest.approx(
        math.radians(30.0 + SLACK_SIGMAS * math.sqrt(lidar.noise_azimuth_deg2)))
    r = rules(limits=limits)
    edges = [camera_body(u=0.0, v=0.0), camera_body(u=640.0, v=480.0, exposure=NOW - 1.0),
             lidar_body(r=limits.lidar_range_max_m, az=-limits.lidar_azimuth_max_rad,
                        el=limits.lidar_elevation_max_rad)]
    for seq, body in enumerate(edges):
        assert r.accept(KEY, message(body, seq=seq)) is not None, body
    assert r.accept(KEY, message(camera_body(u=640.01), seq=9)) is None  # 1280 was the default


def _plausible(body: dict[str, Any], limits: DetectionLimits) -> bool:
    """The rule, written again from its definition (docs/perception.md)."""
    m = body["measurement"]
    if m["kind"] == "camera":
        inside = (0 <= m["u_px"] <= limits.image_width_px
                  and 0 <= m["v_px"] <= limits.image_height_px)
    else:
        inside = (m["range_m"] <= limits.lidar_range_max_m
                  and abs(m["azimuth_rad"]) <= limits.lidar_azimuth_max_rad
                  and abs(m["elevation_rad"]) <= limits.lidar_elevation_max_rad)
    t = body["exposure_unix"]
    return bool(inside and t - NOW <= 0.5 and NOW - t <= 1.0)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(
    st.booleans(),
    st.floats(-2000.0, 2000.0), st.floats(-2000.0, 2000.0),
    st.floats(-1.0, 30.0), st.floats(-math.pi, math.pi), st.floats(-math.pi / 2, math.pi / 2),
    st.floats(-2.0, 1.0),
)
def test_fuzzed_values_are_accepted_exactly_when_plausible(
    camera: bool, u: float, v: float, r: float, az: float, el: float, dt: float,
) -> None:
    body = (camera_body(u=u, v=v, exposure=NOW + dt) if camera
            else lidar_body(r=r, az=az, el=el, exposure=NOW + dt))
    rr = rules()
    got = rr.accept(KEY, message(body, stamp=NOW + max(dt, 0.0)))
    valid = camera or r > 0  # the type refuses a range <= 0
    assert (got is not None) == (valid and _plausible(body, LIMITS))
    assert rr.accepted + rr.dropped_total == 1


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(0, 600), st.integers(0, 255)), min_size=1, max_size=6))
def test_mutated_detections_are_dropped_or_still_valid_and_plausible(
    edits: list[tuple[int, int]],
) -> None:
    data = bytearray(message(lidar_body() if edits[0][0] % 2 else camera_body()))
    for pos, byte in edits:
        data[pos % len(data)] = byte
    r = rules()
    got = r.accept(KEY, bytes(data))
    assert r.accepted + r.dropped_total == 1
    if got is not None:
        body = got.body
        assert got.header.sender == "uav/2" and body.uav_id == 2
        assert _plausible(json.loads(body.model_dump_json()), LIMITS)
        assert Detection.model_validate(body.model_dump()) == body


def test_on_zenoh_only_plausible_detections_reach_the_ground() -> None:
    """A UAV's detections and an attacker's garbage on the same key, through real sessions:
    the ground's subscription delivers the genuine ones and counts the rest."""
    net = LoopbackNet(KEYS)
    try:
        ground = net.listener(GCS)
        uav = net.connector(uav_sender(2))
        attacker = net.connector(uav_sender(3))
        rules_ = ground.rules(Detection, "ground detections", check=detection_check(LIMITS))
        got: list[Received[Detection]] = []
        ground.subscribe(KEYS.all_detections, Detection, got.append, rules=rules_)
        pub = uav.publisher(KEY, Detection, Qos.BULK)

        def fresh(u: float) -> Detection:
            return Detection.model_validate(camera_body(exposure=time.time() - 0.02, u=u))

        wait_for(lambda: got, every=lambda: pub.put(fresh(1.0)), timeout=20.0)
        bad_bodies = [camera_body(u=2000.0), lidar_body(r=40.0), camera_body(uav_id=3),
                      camera_body(exposure=time.time() + 5.0)]
        for i, body in enumerate(bad_bodies):
            attacker.put_raw(KEY, message(body, seq=100 + i, stamp=time.time(), sender="uav/2"))
            attacker.put_raw(KEY, message(camera_body(), seq=200 + i, stamp=time.time(),
                                          sender="uav/3"))
        with pytest.raises(Exception, match="may not publish"):
            attacker.publisher(KEY, Detection)
        pub.put(fresh(2.0))
        wait_for(lambda: any(r.body.measurement.vector()[0] == 2.0 for r in got), timeout=20.0)
        wait_for(lambda: rules_.dropped_total >= 8, timeout=20.0)
        assert all(r.header.boot == uav.boot for r in got)  # only the genuine UAV's
        d = rules_.dropped
        assert d[DropCause.WRONG_SENDER] == 5  # uav/3 as itself (4), uav_id 3 on 2's key
        assert d[DropCause.IMPLAUSIBLE] == 2 and d[DropCause.FUTURE] == 1
    finally:
        net.close_all()


def test_envelope_roundtrip_of_a_detection() -> None:
    d = Detection.model_validate(lidar_body())
    env = Envelope[Detection](header=Header(schema_version=1, sender="uav/2", boot=BOOT, seq=1,
                                            stamp=NOW), body=d)
    assert rules().accept(KEY, encode(env)) is not None
