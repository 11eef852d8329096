"""The console's server against a real ground service on loopback: frames at the push
rate, controls through the operator's path, every bad request refused before the wire."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from protocol.messages import CommandKind
from protocol.testing import wait_for

from .conftest import KEYS, TOKEN, Rig


def frames(rig: Rig, seconds: float) -> list[dict[str, Any]]:
    out = []
    url = rig.base.replace("http://", "ws://") + "/ws"
    with connect(url, open_timeout=10) as ws:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                out.append(json.loads(ws.recv(timeout=max(0.01, end - time.monotonic()))))
            except TimeoutError:
                break
    return out


def post(rig: Rig, payload: object, token: str | None = TOKEN, **headers: str
         ) -> httpx.Response:
    h = {"content-type": "application/json", **headers}
    if token is not None:
        h["authorization"] = f"Bearer {token}"
    data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
    return httpx.post(rig.base + "/api/command", content=data, headers=h, timeout=10)


def test_frames_are_pushed_at_the_push_rate_with_the_uavs_where_they_are(rig: Rig) -> None:
    got = frames(rig, 3.0)
    assert got[0]["type"] == "trails"
    fr = [f for f in got if f["type"] == "frame"]
    assert 5 <= len(fr) <= 3.0 * 10 + 2  # 10 Hz, never more; a loaded machine sends fewer
    with_uav = [f for f in fr if f["uavs"] and f["uavs"][0]["p"] is not None]
    assert with_uav, "UAV 1's reports never reached the page"
    xs = [f["uavs"][0]["p"][0] for f in with_uav]
    assert xs[-1] > xs[0]  # it moves
    assert with_uav[-1]["uavs"][0]["lifecycle"] == "holding"
    assert fr[-1]["mission"] == "console" and fr[-1]["phase"] == "connect"


def test_the_mission_loop_never_waits_for_the_console(rig: Rig) -> None:
    frames(rig, 2.0)
    n = len(rig.ticks)
    wait_for(lambda: len(rig.ticks) > n + 20, 20.0)
    assert max(rig.ticks[n:]) < 0.25  # a tick on a loaded 2-core machine, console or not


def test_a_checked_hold_goes_out_as_the_operator_and_its_answer_is_shown(rig: Rig) -> None:
    r = post(rig, {"action": "hold", "uav": 1, "confirm": True})
    assert r.status_code == 202, r.text
    cmd = wait_for(lambda: rig.uav.seen(), 10.0)[0]
    assert cmd.kind is CommandKind.HOLD and cmd.uav_id == 1
    url = rig.base.replace("http://", "ws://") + "/ws"
    with connect(url, open_timeout=10) as ws:
        def answered() -> dict[str, Any] | None:
            f = json.loads(ws.recv(timeout=10))
            for c in f.get("commands", []):
                if c["done"] and c["results"].get("1", {}).get("result") == "accepted":
                    return c
            return None
        rec = wait_for(answered, 15.0)
    assert rec["action"] == "hold" and rec["uav"] == 1 and rec["id"] == cmd.command_id
    assert {c.command_id for c in rig.uav.seen()} == {cmd.command_id}  # re-sent, same id


def test_infoswarm_hold_takes_the_same_path(rig: Rig) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "infoswarm.cli", "hold", "--uav", "1", "--mission",
         KEYS.mission, "--connect", rig.endpoint, "--wait", "10"],
        capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "UAV 1: accepted" in done.stdout
    (cmd,) = {c.command_id: c for c in rig.uav.seen()}.values()
    assert cmd.kind is CommandKind.HOLD and cmd.uav_id == 1


def test_resume_all_is_start_formation_on_cmd_all(rig: Rig) -> None:
    assert post(rig, {"action": "resume", "uav": None, "confirm": True}).status_code == 202
    cmd = wait_for(lambda: rig.uav.seen(), 10.0)[0]
    assert cmd.kind is CommandKind.START_FORMATION and cmd.uav_id is None


BAD = [
    ({"action": "land", "uav": 1, "confirm": True}, None, {}, 401),
    ({"action": "land", "uav": 1, "confirm": True}, "guessed-token-000000", {}, 403),
    ({"action": "land", "uav": 1, "confirm": True}, TOKEN,
     {"origin": "http://evil.example"}, 403),
    ({"action": "land", "uav": 1}, TOKEN, {}, 422),
    ({"action": "takeoff", "uav": 1, "confirm": True}, TOKEN, {}, 422),
    ({"action": "land", "uav": "1", "confirm": True}, TOKEN, {}, 422),
    (b"{\"action\": ", TOKEN, {}, 400),
]


def test_bad_requests_are_refused_and_nothing_reaches_a_companion(rig: Rig) -> None:
    for payload, token, headers, status in BAD:
        r = post(rig, payload, token, **headers)
        assert r.status_code == status, (payload, token, headers, r.text)
        assert r.json()["error"]
    time.sleep(1.5)  # what would have been sent would be here by now (loopback, 0.5 s resend)
    assert rig.uav.seen() == []
    assert rig.console.server.console.refused == len(BAD)
    assert rig.console.controller.book.view() == []


def test_a_page_of_another_origin_gets_no_frames(rig: Rig) -> None:
    url = rig.base.replace("http://", "ws://") + "/ws"
    with pytest.raises((InvalidStatus, ConnectionError, OSError)), \
            connect(url, open_timeout=10, origin="http://evil.example") as ws:  # type: ignore[arg-type]
        ws.recv(timeout=5)


def test_the_page_and_its_assets_come_from_the_package(rig: Rig) -> None:
    page = httpx.get(rig.base + "/", timeout=10)
    assert page.status_code == 200 and "console.js" in page.text
    assert "default-src 'self'" in page.headers["content-security-policy"]
    for asset in ("/static/console.js", "/static/console.css"):
        assert httpx.get(rig.base + asset, timeout=10).status_code == 200
    assert "http" not in page.text.replace("http-equiv", "")  # nothing from elsewhere
    info = httpx.get(rig.base + "/api/info", timeout=10).json()
    assert info == {"mode": "live", "mission": "console", "controls": True,
                    "view_needs_token": False, "auth": "token", "refused": 0}


def test_off_loopback_even_viewing_needs_the_token(tmp_path: Path) -> None:
    from gcs.console.controls import TokenAuth
    from gcs.console.replay import MissionReplay
    from gcs.console.server import ConsoleApp, ConsoleServer
    from gcs.console.settings import ConsoleSettings

    from .test_replay import write_log

    write_log(tmp_path / "mission.jsonl")
    assert ConsoleApp(ConsoleSettings(host="192.0.2.1"), MissionReplay(
        tmp_path / "mission.jsonl"), TokenAuth(TOKEN), None).view_needs_token
    server = ConsoleServer(ConsoleSettings(port=0, view_needs_token=True),
                           MissionReplay(tmp_path / "mission.jsonl"), TokenAuth(TOKEN))
    server.start()
    try:
        url = server.url.replace("http://", "ws://") + "ws"
        for query in ("", "?token=wrong-token-0000000"):
            with pytest.raises(InvalidStatus):
                connect(url + query, open_timeout=10)
        with connect(f"{url}?token={TOKEN}", open_timeout=10) as ws:
            assert json.loads(ws.recv(timeout=10))["type"] == "replay"
        assert httpx.get(server.url + "api/info", timeout=10).json()["view_needs_token"]
    finally:
        server.stop()
