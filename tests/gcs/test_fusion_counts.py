"""The ground's account of its detections (gcs.service.GroundService.log_fusion): the
fusion's counts logged once a second, the live view's share of late detections, and the
summary's, from a stream of which every fourth detection reaches the ground 0.5 s after
its exposure (past the 0.2 s reorder window, behind later ones)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.testing import KEYS, Network
from gcs.missionlog import LogKind, LogRecord, MissionLog, read_log
from gcs.perception_summary import perception_figures
from gcs.service import GroundService
from gcs.settings import GroundSettings
from gcs.tracking.synthetic import simulate
from infoswarm.domain.plan import Sensor
from protocol.keys import GCS

SIX = np.array([[6.0 * np.cos(a), 6.0 * np.sin(a), 2.0] for a in np.linspace(0, 5, 6)])


def test_late_detections_are_counted_live_and_in_the_log(network: Network,
                                                          tmp_path: Path) -> None:
    scen = simulate(SIX, [Sensor.CAMERA] * 5 + [Sensor.LIDAR], duration_s=12.0,
                    rng=np.random.default_rng(2))
    arrivals = sorted(
        ((d.exposure_unix + (0.5 if k % 4 == 3 else 0.01), k, d)
         for k, d in enumerate(scen.detections)), key=lambda a: a[0])
    settings = GroundSettings(mission=KEYS.mission, key_root=KEYS.root,
                              zenoh=network.client_settings)
    mlog = MissionLog(tmp_path / "mission.jsonl")
    service = GroundService(settings, network.client(GCS), mlog)
    t0 = arrivals[0][0]
    try:
        mlog.write(t0, LogKind.EVENT, {"phase": "track", "reason": ""})
        next_log = t0
        for received, _, det in arrivals:
            if received >= next_log:  # the service's tick, once a second
                service.log_fusion(received)
                next_log = received + 1.0
            service.target.on_detection(det, received)
        assert service.late_share() == pytest.approx(0.25, abs=0.03)  # the last 10 s
        service.log_fusion(arrivals[-1][0])
    finally:
        service.close()
        mlog.close()
    records = list(read_log(mlog.path))
    fusion = [r for r in records if r.kind is LogKind.FUSION]
    assert len(fusion) >= 12 and fusion[-1].body["reorder_window_s"] == 0.2
    counts = service.target.counters()
    assert fusion[-1].body["late"] == counts.late > 0
    f = perception_figures([*records, LogRecord(arrivals[-1][0] + 1, LogKind.EVENT,
                                                {"phase": "land", "reason": ""})])
    assert f.fusion is not None and f.late_share == pytest.approx(0.25, abs=0.03)
