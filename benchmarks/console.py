"""Benchmarks of the operator's web console (issue 13, "Targets"): prints medians.

``page``: the page at 48 UAVs. A synthetic 48-UAV mission (a 48-slot plan, UAVs circling
their slots, the target moving, 30 s trails) is fed to the console's live source at the
push rate (10 Hz) and drawn by the system's Chromium, headless. Per frame drawn, the
page's own timing (``performance.now()`` around parse + draw) and Chromium's
``ScriptDuration`` (DevTools ``Performance.getMetrics``, all script the page ran) over the
frames drawn. Target: <= 10 ms of script per frame. Also: the server's cost of one frame
(build + JSON) at 48 UAVs, as % of a core at the push rate.

``cpu``: the ground service's CPU with and without one browser. ``infoswarm demo --web``
flies ``--uavs`` UAVs; once it tracks, windows of ``--window`` s alternate between no
browser and one Chromium page on the console; the demo process's CPU (the ground service
and the console; the companions, vehicles and browser are other processes) is read from
``/proc/<pid>/stat`` per window. Target: the median rise <= 3 percentage points of a core.

Run (the ``cpu`` one under the shared lock, it flies a demo)::

    .venv/bin/python benchmarks/console.py page [--seconds 20]
    flock /tmp/infoswarm-heavy.lock .venv/bin/python benchmarks/console.py cpu [--uavs 6]
"""

from __future__ import annotations

import argparse
import math
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]

import numpy as np  # noqa: E402

from gcs.console.controls import CommandBook  # noqa: E402
from gcs.console.live import LiveFeed  # noqa: E402
from gcs.console.server import ConsoleServer, LiveSource  # noqa: E402
from gcs.console.settings import ConsoleSettings  # noqa: E402
from gcs.console.testing import browser_page, find_chromium  # noqa: E402
from gcs.console.view import ConsoleInput, TargetView  # noqa: E402
from gcs.fleet import UavRecord  # noqa: E402
from gcs.mission import Event, Phase  # noqa: E402
from gcs.planning.settings import PlanSettings  # noqa: E402
from infoswarm.domain.plan import Plan, PlanFigures, Sensor, Slot  # noqa: E402
from infoswarm.procstat import cpu_seconds  # noqa: E402
from protocol.messages import GeodeticOrigin, Lifecycle, UavState, UavStatus  # noqa: E402


def synthetic_plan(n: int) -> Plan:
    """n slots on three rings about the target, a ring graph with spokes to the leader."""
    slots = []
    for k in range(n):
        ring = k % 3
        az = 2 * math.pi * k / n
        r = 6.0 + 3.0 * ring
        slots.append(Slot(index=k, sensor=Sensor.LIDAR if k % 6 == 0 else Sensor.CAMERA,
                          offset=(r * math.cos(az), r * math.sin(az), 2.0 * (ring - 1)),
                          uav_id=k))
    edges = {(k, (k + 1) % n) if k < (k + 1) % n else ((k + 1) % n, k) for k in range(n)}
    edges |= {(0, k) for k in range(2, n, 8)}
    figs = PlanFigures(logdet_f=40.0, objective_j=35.0, gamma=3.0, sinr_mean_db=15.0,
                       sinr_min_db=11.0, sinr_floor_met=True)
    return Plan(plan_id="bench-48", created_unix=1.0, variant="synthetic",
                target=(0.0, 0.0, 8.0), slots=tuple(slots), edges=tuple(sorted(edges)),
                leader=0, figures=figs)


def synthetic_input(plan: Plan, t: float, t0: float) -> ConsoleInput:
    target = np.array([5.0 * math.cos(0.05 * t), 5.0 * math.sin(0.05 * t), 8.0])
    uavs: dict[int, UavRecord] = {}
    for s in plan.slots:
        k = s.index
        wob = 0.5 * np.array([math.cos(0.7 * t + k), math.sin(0.9 * t + k), 0.0])
        p = target + np.asarray(s.offset) + wob
        yaw = math.atan2(-s.offset[1], -s.offset[0])
        st = UavState(uav_id=k, position=tuple(p), velocity=(0.0, 0.0, 0.0), yaw=yaw, stamp=t)
        status = UavStatus(uav_id=k, sensor=s.sensor, lifecycle=Lifecycle.IN_FORMATION,
                           mode="offboard", armed=True, link_age_s=0.02)
        uavs[k] = UavRecord(k, alive=True, state=st, state_rx=t, status=status, status_rx=t)
    cov = np.diag([0.01, 0.02, 0.005])
    return ConsoleInput(
        mode="live", mission="bench", now=t, started=t0, phase="track",
        origin=GeodeticOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0), plan=plan,
        plan_settings=PlanSettings(), target=TargetView(target, np.zeros(3), cov),
        truth=tuple(target + 0.05), uavs=uavs, online={u: True for u in uavs},
        events=tuple(Event(t0 + i, Phase(p), "synthetic") for i, p in enumerate(
            ("connect", "plan", "arm", "takeoff", "formation", "track"))),
        notices=tuple(Event(t0 + i, Phase.TRACK, f"notice {i}") for i in range(10)),
    )


def bench_page(args: argparse.Namespace) -> int:
    path, why = find_chromium()
    if path is None:
        print(f"skipped: {why}")
        return 2
    settings = ConsoleSettings(port=0, push_hz=10.0)
    feed = LiveFeed(settings.push_hz)
    source = LiveSource(feed, CommandBook(), settings)
    server = ConsoleServer(settings, source)
    server.start()
    plan = synthetic_plan(args.uavs)
    stop = threading.Event()
    t0 = time.time()

    def mission_loop() -> None:  # the push rate's worth of inputs; offer's own rate limit
        while not stop.is_set():
            if feed.clients > 0:
                feed.channel.put(synthetic_input(plan, time.time(), t0))
            time.sleep(settings.push_hz ** -1)

    loop = threading.Thread(target=mission_loop, daemon=True)
    loop.start()
    try:
        with browser_page((1600, 1000)) as page:
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")
            page.goto(server.url)
            page.wait_for_function(f"document.querySelectorAll('#uavs tbody tr').length"
                                   f" === {args.uavs}", timeout=30000)
            time.sleep(3.0)  # trails fill, the JIT warms
            page.evaluate("() => { window.infoswarmConsole.perf.renderMs.length = 0; }")
            f0 = page.evaluate("window.infoswarmConsole.perf.frames")
            m0 = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
            time.sleep(args.seconds)
            m1 = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
            stats: dict[str, Any] = page.evaluate("window.infoswarmConsole.stats()")
            f1 = stats["frames"]
            page.screenshot(path=str(Path(tempfile.gettempdir()) / "console-48.png"))
    finally:
        stop.set()
        loop.join(2)
        server.stop()
    drawn = f1 - f0
    script_ms = 1000.0 * (m1["ScriptDuration"] - m0["ScriptDuration"]) / max(1, drawn)
    task_ms = 1000.0 * (m1["TaskDuration"] - m0["TaskDuration"]) / max(1, drawn)
    build_ms = 1000.0 * source.build_s / max(1, source.built)
    print(f"console page, {args.uavs} UAVs, {args.seconds:.0f} s at {settings.push_hz:.0f} Hz, "
          f"Chromium {path}")
    print(f"  frames drawn {drawn} ({drawn / args.seconds:.1f}/s), "
          f"replaced before drawn {stats['replaced']}")
    print(f"  page timing, parse + draw per frame: p50 {stats['p50']:.2f} ms, "
          f"p95 {stats['p95']:.2f} ms, max {stats['max']:.2f} ms")
    print(f"  Chromium ScriptDuration per frame drawn: {script_ms:.2f} ms "
          f"(all main-thread tasks: {task_ms:.2f} ms)   target <= 10 ms")
    print(f"  server: one frame built + JSON {build_ms:.2f} ms = "
          f"{build_ms * settings.push_hz / 10:.2f} % of a core at {settings.push_hz:.0f} Hz")
    ok = script_ms <= 10.0
    print("  PASS" if ok else "  FAIL")
    return 0 if ok else 1


def bench_cpu(args: argparse.Namespace) -> int:
    path, why = find_chromium()
    if path is None:
        print(f"skipped: {why}")
        return 2
    out = Path(tempfile.mkdtemp(prefix="console-cpu-"))
    duration = args.window * 2 * args.pairs + 30
    proc = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "demo", "--uavs", str(args.uavs), "--duration",
         str(duration), "--no-live", "--out", str(out), "--web", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout or []), daemon=True).start()
    idle: list[float] = []
    served: list[float] = []
    try:
        deadline = time.monotonic() + 300
        url = None
        while url is None and time.monotonic() < deadline:
            m = re.search(r"operator console: (\S+)", "".join(lines))
            url = m.group(1) if m else None
            time.sleep(0.2)
        assert url is not None, "".join(lines)
        log = out / "mission.jsonl"
        while '"phase":"track"' not in (log.read_text() if log.exists() else ""):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("the demo did not reach the track phase")
            time.sleep(0.5)
        with browser_page() as page:
            for k in range(2 * args.pairs):
                with_client = k % 2 == 1
                if with_client:
                    page.goto(url)
                    page.wait_for_selector("#uavs tbody tr", timeout=30000)
                else:
                    page.goto("about:blank")
                time.sleep(1.0)  # the change settles (connect, first frames / disconnect)
                c0, w0 = cpu_seconds(proc.pid), time.monotonic()
                time.sleep(args.window)
                pct = 100.0 * (cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
                (served if with_client else idle).append(pct)
                print(f"  window {k}: {'one browser' if with_client else 'no browser '} "
                      f"{pct:5.1f} % of a core", flush=True)
    finally:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
    rise = statistics.median(served) - statistics.median(idle)
    pairs = [s - i for i, s in zip(idle, served, strict=True)]
    print(f"ground service (demo process), {args.uavs} UAVs tracking, {args.pairs} pairs of "
          f"{args.window:.0f} s windows, interleaved")
    print(f"  no browser:  median {statistics.median(idle):.1f} % of a core")
    print(f"  one browser: median {statistics.median(served):.1f} % of a core")
    print(f"  rise: {rise:+.1f} percentage points (per pair: "
          f"{', '.join(f'{p:+.1f}' for p in pairs)}; median {statistics.median(pairs):+.1f})"
          f"   target <= 3")
    ok = rise <= 3.0
    print("  PASS" if ok else "  FAIL")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("page", help="script per frame in Chromium at 48 UAVs")
    p.add_argument("--uavs", type=int, default=48)
    p.add_argument("--seconds", type=float, default=20.0)
    c = sub.add_parser("cpu", help="the ground service's CPU with and without a browser")
    c.add_argument("--uavs", type=int, default=6)
    c.add_argument("--window", type=float, default=6.0)
    c.add_argument("--pairs", type=int, default=4)
    args = ap.parse_args()
    return bench_page(args) if args.what == "page" else bench_cpu(args)


if __name__ == "__main__":
    sys.exit(main())
