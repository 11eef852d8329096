"""The console in a real browser, for tests and benchmarks: the system's Chromium, headless.

Playwright (a dev dependency) drives the Chromium that the machine has (Debian's
``chromium``), through its executable path: no browser is downloaded, nothing leaves the
machine (no first-run, sync, component updates or background networking; a fresh profile
each time). :func:`find_chromium` says where it is, or why the browser tests skip.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CHROMIUM_ARGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)
CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser")


def find_chromium() -> tuple[str | None, str]:
    """(path, "") of a usable Chromium with Playwright importable, or (None, why not)."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return None, "Playwright for Python is not installed (pip install -e '.[dev]')"
    env = os.environ.get("INFOSWARM_CHROMIUM")
    for path in (env, *CANDIDATES, shutil.which("chromium")):
        if path and Path(path).is_file() and os.access(path, os.X_OK):
            return path, ""
    return None, ("no Chromium found (apt-get install chromium, or set INFOSWARM_CHROMIUM): "
                  "the browser tests are skipped")


@contextmanager
def browser_page(viewport: tuple[int, int] = (1400, 1000)) -> Iterator[Any]:
    """A fresh headless Chromium page (Playwright ``Page``); closed on exit."""
    from playwright.sync_api import sync_playwright

    path, why = find_chromium()
    if path is None:
        raise RuntimeError(why)
    profile = tempfile.mkdtemp(prefix="infoswarm-chromium-")
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                profile, executable_path=path, headless=True, args=list(CHROMIUM_ARGS),
                viewport={"width": viewport[0], "height": viewport[1]},
                bypass_csp=True,  # Playwright's own waits evaluate strings in the page
            )
            try:
                page = ctx.pages[0] if ctx.pages else ctx.new_page()
                yield page
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
