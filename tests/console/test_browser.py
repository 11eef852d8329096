"""The page in a real browser (the system's Chromium, headless): a replay with its slider,
and the live controls against a ground service on loopback. Skipped, with the reason,
where no Chromium is installed (scripts/test says so too)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.console.replay import MissionReplay
from gcs.console.server import ConsoleServer
from gcs.console.settings import ConsoleSettings
from gcs.console.testing import browser_page, find_chromium

from .conftest import TOKEN, Rig
from .test_replay import T0, write_log

CHROMIUM, WHY = find_chromium()
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason=WHY)


@pytest.fixture
def page() -> Iterator[Any]:
    with browser_page() as p:
        errors: list[str] = []
        p.on("pageerror", lambda e: errors.append(str(e)))
        p.errors = errors
        yield p
        assert errors == [], errors


def test_a_replayed_mission_with_its_time_slider(tmp_path: Path, page: Any) -> None:
    log = tmp_path / "mission.jsonl"
    write_log(log)
    server = ConsoleServer(ConsoleSettings(port=0), MissionReplay(log))
    server.start()
    try:
        requested: list[str] = []
        page.on("request", lambda r: requested.append(r.url))
        page.goto(server.url)
        page.wait_for_selector("#uav-0", timeout=15000)
        assert page.text_content("#phase") == "connect"
        assert page.is_visible("#replay")
        assert not page.is_visible("#hold-all")  # a replay has no controls
        page.evaluate("t => { const s = document.getElementById('slider'); s.value = String(t);"
                      " s.dispatchEvent(new Event('input')); }", T0 + 13.5)
        page.wait_for_function("document.getElementById('phase').textContent === 'hold'",
                               timeout=15000)
        chip = page.locator("#commands .chip[data-uav='0']")
        assert chip.get_attribute("data-result") == "accepted"
        assert "in_formation" in page.inner_text("#uav-0")
        assert "47.100000" in page.inner_text("#origin")
        page.screenshot(path=str(tmp_path / "replay.png"))
        assert all(u.startswith(server.url) for u in requested), requested  # nothing external
    finally:
        server.stop()


def test_hold_from_the_page_is_confirmed_sent_and_answered(rig: Rig, page: Any,
                                                           tmp_path: Path) -> None:
    page.goto(rig.console.url + "#token=" + TOKEN)
    page.wait_for_selector("#uav-1", timeout=15000)
    assert "token" not in page.url  # the token leaves the address bar at once
    page.click("#hold-all")
    assert page.is_visible("#confirm")
    assert rig.uav.seen() == []  # asking is not sending
    page.click("#confirm-no")
    assert not page.is_visible("#confirm")
    page.click("#uav-1 button[data-action='hold']")
    assert "UAV 1" in page.inner_text("#confirm-text")
    page.click("#confirm-yes")
    page.wait_for_selector("#commands .chip[data-uav='1'][data-result='accepted']",
                           timeout=20000)
    (cmd,) = {c.command_id: c for c in rig.uav.seen()}.values()
    assert cmd.uav_id == 1 and cmd.kind.value == "hold"
    page.screenshot(path=str(tmp_path / "live.png"))


def test_without_the_token_the_controls_are_locked_and_a_wrong_one_is_refused(
        rig: Rig, page: Any) -> None:
    page.goto(rig.console.url)
    page.wait_for_selector("#uav-1", timeout=15000)
    assert page.is_disabled("#hold-all")
    assert page.is_visible("#token-form")
    page.fill("#token-input", "a-wrong-token-000000")
    page.click("#token-form button")
    page.click("#land-all")
    page.click("#confirm-yes")
    page.wait_for_function("document.getElementById('cmd-error').textContent.includes('403')",
                           timeout=15000)
    assert "wrong operator token" in page.inner_text("#cmd-error")
    assert page.is_disabled("#hold-all")  # the bad token is forgotten
    assert rig.uav.seen() == []
