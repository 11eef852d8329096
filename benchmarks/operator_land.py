"""The operator's land of a dense formation, end to end: no UAV lands onto another.

    flock /tmp/infoswarm-heavy.lock .venv/bin/python benchmarks/operator_land.py [--uavs 24]
        [--word land|return]

Runs ``infoswarm demo`` (insecure, every UAV planned, its web console on loopback) and,
a few seconds into the tracking phase, gives the operator's ``land`` through the console
(``POST /api/command``): it goes straight to the companions, so the swarm lands from its
slots, without the ground's landing formation. At 24 UAVs the plan stacks slots closer
than d_sep across (docs/mission.md). Each companion checks its own landing column
(``companion.control.column``): the upper UAV of a stacked pair holds; once the others are
down the ground moves the held ones to clear columns and lands them
(``gcs.landing.clear_places``). Prints the mission's notices from the land on, the
closest two UAVs came after it (the summary's ``min_separation``), the
closest two touchdown points, and the demo's verdict. With ``--root`` another checkout
runs instead (e.g. the code before the column check, for a side-by-side).

``--word return`` gives the operator's ``return`` instead: each companion flies home by
the formation law, to 5 m over its launch point, separation keeping on, and lands there
(``companion.landing``; ``return_flight = "formation"``, the default). The closest pass
after the word measures the whole way home. ``--root`` a checkout before that
(``d02ff15``) flies the autopilots' RTL: every UAV climbs to one return altitude and flies
straight home, the paths converging on the homes.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from gcs.missionlog import LogKind, LogRecord, read_log
from gcs.summary import collect, min_separation

PORT = 8765


def _records(path: Path) -> list[LogRecord]:
    return list(read_log(path)) if path.exists() else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=24)
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent,
                    help="the checkout whose code flies (default: this one)")
    ap.add_argument("--out", type=Path, default=None, help="keep the demo's output here")
    ap.add_argument("--word", choices=("land", "return"), default="land",
                    help="the operator's word, 5 s into tracking")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="operator-land-"))
    env = {**os.environ, "PYTHONPATH": str(args.root)}
    demo = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "demo", "--uavs", str(args.uavs),
         "--duration", "60", "--no-live", "--web", f"127.0.0.1:{PORT}", "--insecure",
         "--out", str(out), "--set", "plan.allocation.threshold=-1000.0",
         "--set", "phases.formation_timeout_s=60", "--set", "phases.connect_timeout_s=120.0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=args.root, env=env)
    lines: list[str] = []
    assert demo.stdout is not None
    stdout = demo.stdout
    threading.Thread(target=lambda: lines.extend(stdout), daemon=True).start()
    start = time.monotonic()

    def phases() -> list[str]:
        return [r.body["phase"] for r in _records(out / "mission.jsonl")
                if r.kind is LogKind.EVENT]

    token = None
    while token is None and time.monotonic() - start < 120 and demo.poll() is None:
        token = next((m.group(1) for line in lines
                      if (m := re.search(r"#token=([A-Za-z0-9_\-]+)", line))), None)
        time.sleep(0.5)
    while "track" not in phases() and time.monotonic() - start < 400 and demo.poll() is None:
        time.sleep(1.0)
    if token is None or "track" not in phases():
        print("the demo did not reach the tracking phase:\n" + "".join(lines[-20:]))
        demo.kill()
        return 1
    time.sleep(5.0)
    request = urllib.request.Request(
        f"http://127.0.0.1:{PORT}/api/command", method="POST",
        data=json.dumps({"action": args.word, "uav": None, "confirm": True}).encode(),
        headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    urllib.request.urlopen(request, timeout=30).read()
    code = demo.wait(timeout=600)
    records = _records(out / "mission.jsonl")
    t0 = records[0].t
    landed_at = next(r.t for r in records if r.kind is LogKind.EVENT
                     and r.body["reason"] == f"{args.word} at the operator's word")
    for r in records:
        if r.kind in (LogKind.EVENT, LogKind.NOTICE) and r.t >= landed_at:
            print(f"  {r.t - t0:6.1f} s  {r.kind.value:6s}  {r.body['reason'][:110]}")
    after = collect(r for r in records if r.kind is not LogKind.STATE or r.t >= landed_at)
    closest = min_separation(after)  # the summary's: states interpolated at one instant
    last = {u: seq[-1][1] for u, seq in after.states.items() if seq}
    touch = min((math.dist(last[i], last[j]), i, j) for i, j in itertools.combinations(last, 2))
    shown = "none (fewer than two UAVs heard)" if closest is None else f"{closest:.2f} m"
    print(f"closest after the {args.word}: {shown}; closest touchdown points: "
          f"{touch[0]:.2f} m (UAVs {touch[1]}, {touch[2]}); d_sep 2 m")
    print(f"demo exit {code} ({'succeeded' if code == 0 else 'failed'}); output in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
