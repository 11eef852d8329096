"""The sensor seam as the companion's settings say: the UDP source and the publisher."""

from __future__ import annotations

from companion.sensing.publisher import DetectionPublisher
from companion.sensing.source import UdpDetectionSource
from companion.settings import CompanionSettings
from infoswarm.domain.detection import Detection
from protocol.transport import Qos, Transport


def open_detections(settings: CompanionSettings, transport: Transport) -> DetectionPublisher:
    """The publisher of ``settings.detections`` on this UAV's detection key.

    Detections go out in bulk (``Qos.BULK``: behind the states on every queue, and dropped
    under congestion rather than queued: the control loop publishes them and must never
    block on the network)."""
    d = settings.detections
    source = UdpDetectionSource(
        d.udp_port, d.limits, max_datagram_bytes=d.max_datagram_bytes, max_per_poll=d.max_per_tick,
        max_wait_s=d.max_age_s,  # older than that at the publisher anyway, unread
    )
    try:
        pub = transport.publisher(
            transport.keys.detection(settings.uav_id), Detection, Qos.BULK
        )
    except BaseException:
        source.close()
        raise
    return DetectionPublisher(
        settings.uav_id, settings.sensor, source, pub.put,
        position_sigma_m=d.position_sigma_m, pose_history_s=d.pose_history_s,
        max_pose_gap_s=d.max_pose_gap_s, pose_wait_s=d.pose_wait_s, max_age_s=d.max_age_s,
        max_ahead_s=d.max_ahead_s, close=pub.close,
        clock_offset=lambda: transport.clock.offset_s,  # local exposures to mission time
    )
