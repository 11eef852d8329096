"""The operator's live view: every UAV up to 12; at 48 a summary line, every UAV offline
or in a failsafe, and the worst slot errors."""

from __future__ import annotations

import io
import time

import numpy as np
from rich.console import Console

from companion.testing import make_plan
from gcs.fleet import UavRecord
from gcs.live_view import FULL_TABLE_UP_TO, LiveSnapshot, render
from gcs.mission import Phase
from gcs.planning.settings import CommsSettings
from infoswarm.domain.plan import Sensor
from protocol.messages import Failsafe, Lifecycle, UavState, UavStatus


def _snapshot(n: int, failsafes: dict[int, Failsafe], offline: set[int]) -> LiveSnapshot:
    offsets = [(8.0 * np.cos(k), 8.0 * np.sin(k), 3.0 + 0.1 * k) for k in range(n)]
    plan = make_plan(offsets, list(range(n)), complete=False)
    target = np.zeros(3)
    now = time.time()
    uavs = {}
    for i in range(n):
        err = 0.01 * i  # UAV i is i cm from its slot: the worst are the highest ids
        pos = tuple(float(x) for x in np.add(offsets[i], (err, 0.0, 0.0)))
        uavs[i] = UavRecord(
            uav_id=i, alive=i not in offline,
            state=UavState(uav_id=i, position=pos, velocity=(0, 0, 0), yaw=0.0, stamp=now),
            status=UavStatus(uav_id=i, sensor=Sensor.CAMERA, lifecycle=Lifecycle.IN_FORMATION,
                             mode="OFFBOARD", armed=True, link_age_s=0.01,
                             failsafe=failsafes.get(i, Failsafe.NONE)),
        )
    return LiveSnapshot(now=now, started=now - 30.0, phase=Phase.TRACK, plan=plan,
                        target=target, uavs=uavs, online={i: i not in offline for i in range(n)},
                        notices=(), comms=CommsSettings())


def _text(snap: LiveSnapshot) -> str:
    console = Console(width=140, record=True, file=io.StringIO())
    console.print(render(snap))
    return console.export_text()


def _rows(text: str) -> list[int]:
    out = []
    for line in text.splitlines():
        cells = line.replace("│", " ").split()
        if len(cells) >= 2 and cells[0].isdigit() and cells[1] in ("camera", "lidar"):
            out.append(int(cells[0]))
    return out


def test_a_small_swarm_shows_every_uav() -> None:
    text = _text(_snapshot(6, {}, set()))
    assert _rows(text) == list(range(6))
    assert "UAVs:" not in text  # no summary line


def test_at_48_the_summary_every_alarm_and_the_worst_errors() -> None:
    failsafes = {3: Failsafe.NEIGHBOUR_STALE, 17: Failsafe.TARGET_LOST, 30: Failsafe.GCS_LOST}
    text = _text(_snapshot(48, failsafes, offline={5}))
    rows = _rows(text)
    assert len(rows) == FULL_TABLE_UP_TO
    assert {3, 5, 17, 30} <= set(rows)  # every failsafe and the offline one
    worst = set(range(48)) - {3, 5, 17, 30}
    assert set(rows) - {3, 5, 17, 30} == set(sorted(worst)[-(FULL_TABLE_UP_TO - 4):])
    assert "48 UAVs:" in text and "failsafe/offline 4" in text
    assert "slot error median" in text and "max 0.47 m" in text
    assert "36 more UAVs" in text
    for fs in failsafes.values():
        assert fs.value in text


def test_more_alarms_than_rows_shows_every_alarm() -> None:
    failsafes = {i: Failsafe.TARGET_LOST for i in range(0, 48, 2)}
    rows = _rows(_text(_snapshot(48, failsafes, set())))
    assert set(failsafes) <= set(rows) and len(rows) == len(failsafes)


def test_detections_too_late_to_fuse_are_on_the_track_line_from_one_percent() -> None:
    from dataclasses import replace

    snap = replace(_snapshot(6, {}, set()), track_status="tracking", track_sigma_m=0.01)
    assert "too late to fuse" not in _text(replace(snap, late_share=0.005))
    assert "too late to fuse" not in _text(snap)  # no counts yet
    assert "39% of detections too late to fuse" in _text(replace(snap, late_share=0.39))


def test_each_uavs_loop_rate_is_shown_and_a_slow_swarm_said_in_the_summary() -> None:
    from dataclasses import replace

    snap = _snapshot(6, {}, set())
    snap = replace(snap, uavs={u: replace(r, loop_hz=49.6 if u else 12.4, state_rx=snap.now)
                               for u, r in snap.uavs.items()})
    text = _text(snap)
    assert "loop Hz" in text
    row0 = next(line for line in text.splitlines() if line.replace("│", " ").split()[:1] == ["0"])
    assert " 12 " in row0.replace("│", " ")
    big = _snapshot(48, {}, set())
    slow = replace(big, uavs={u: replace(r, loop_hz=12.0 + 0.1 * u, state_rx=big.now - 0.1)
                              for u, r in big.uavs.items()})
    assert "loops median 14 Hz, slowest 12" in _text(slow)
    silent = replace(slow, now=big.now + 1.0)  # no state for 1.1 s: every loop at 0
    assert "loops median 0 Hz, slowest 0" in _text(silent)
    assert "loops median" not in _text(big)  # no rates heard yet
