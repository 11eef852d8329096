"""The web console in a real browser during the demo: every UAV moves on the map, the phase
changes, "hold all" (confirmed) brings every companion to holding, as the mission log
shows; then "land all" ends the mission. A screenshot of the page in flight is saved
(and copied to $INFOSWARM_CONSOLE_SCREENSHOT when set, e.g. docs/console.png)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from gcs.console.testing import browser_page, find_chromium
from protocol.testing import wait_for

CHROMIUM, WHY = find_chromium()
UAVS = 3


def read_log(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue  # the last line may be half written
    return out


def positions(page: Any) -> dict[int, list[float]]:
    got: dict[str, list[float]] = page.evaluate(
        "() => { const f = window.infoswarmConsole.state.frame; const o = {};"
        " if (f) for (const u of f.uavs) if (u.p) o[u.id] = u.p; return o; }")
    return {int(k): v for k, v in got.items()}


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=WHY)
@pytest.mark.timeout(400)
def test_the_console_shows_the_demo_and_holds_it(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "demo", "--uavs", str(UAVS), "--duration",
         "20", "--no-live", "--out", str(out), "--web", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, COLUMNS="200"),
    )
    lines: list[str] = []
    url_seen = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if "operator console:" in line:
                url_seen.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert url_seen.wait(120), "the demo printed no console address:\n" + "".join(lines)
        url = re.search(r"operator console: (\S+)", "".join(lines))
        assert url is not None
        with browser_page() as page:
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url.group(1))
            page.wait_for_function(
                f"document.querySelectorAll('#uavs tbody tr').length === {UAVS}",
                timeout=90000)
            first_phase = page.text_content("#phase")
            start = wait_for(lambda: len(positions(page)) == UAVS and positions(page), 60)

            def all_moved() -> bool:
                now = positions(page)
                return all(sum((a - b) ** 2 for a, b in zip(now[u], start[u], strict=True))
                           > 1.0 for u in start)

            wait_for(all_moved, 150, poll_s=0.2)  # every UAV more than 1 m from where it was
            wait_for(lambda: page.text_content("#phase") == "track", 150, poll_s=0.2)
            assert first_phase != "track"
            shot = tmp_path / "console.png"
            page.screenshot(path=str(shot))
            page.click("#hold-all")
            assert "ALL UAVs" in page.inner_text("#confirm-text")
            page.click("#confirm-yes")
            page.wait_for_function(
                "() => { const li = document.querySelector('#commands li[data-action=hold]');"
                " return li && li.dataset.done === 'true'; }", timeout=30000)
            results = {c.get_attribute("data-uav"): c.get_attribute("data-result")
                       for c in page.locator("#commands li[data-action=hold] .chip").all()}
            assert results == {str(u): "accepted" for u in range(UAVS)}, results
            wait_for(lambda: page.text_content("#phase") == "hold", 30, poll_s=0.2)

            log = out / "mission.jsonl"

            def holding_in_log() -> set[int] | None:
                recs = read_log(log)
                sent = [r["t"] for r in recs if r["kind"] == "command"
                        and r["body"].get("kind") == "hold"
                        and r["body"].get("sender") == "operator"]
                if not sent:
                    return None
                held = {r["body"]["uav_id"] for r in recs if r["kind"] == "status"
                        and r["t"] > sent[0] and r["body"]["lifecycle"] == "holding"}
                return held if held == set(range(UAVS)) else None

            wait_for(holding_in_log, 30, poll_s=0.5)
            page.wait_for_function(
                "[...document.querySelectorAll('#uavs tbody tr')].every("
                "r => r.dataset.lifecycle === 'holding')", timeout=30000)
            page.screenshot(path=str(tmp_path / "console-hold.png"))
            page.click("#land-all")
            page.click("#confirm-yes")
            wait_for(lambda: proc.poll() is not None, 180, poll_s=0.5)
            assert errors == [], errors
        if os.environ.get("INFOSWARM_CONSOLE_SCREENSHOT"):
            shutil.copy(shot, os.environ["INFOSWARM_CONSOLE_SCREENSHOT"])
        events = [r["body"]["phase"] for r in read_log(out / "mission.jsonl")
                  if r["kind"] == "event"]
        assert "hold" in events and events[-1] == "done", events
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        reader.join(10)
        if proc.stdout is not None:
            proc.stdout.close()
