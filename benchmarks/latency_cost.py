"""What the detections' latency costs the estimate: a flown mission's fused detections
replayed through the fusion as flown, and as if each had reached the ground a fixed time
after its exposure.

    .venv/bin/python benchmarks/latency_cost.py out/demo [--latencies-ms 0 10 40 80]

It reads the demo's output folder (``mission.jsonl``, ``ground_settings.json``), takes the
``detection`` records (those the fusion took in; the ones it dropped as late are not in
the log) and feeds them to a new :class:`gcs.tracking.fusion.DetectionTracker` with the ground's
fusion settings: once at the times the ground received them, once per latency at exposure +
latency. At each ``track`` record's stamp in the track phase (the instants the ground
estimated the target, as flown) it takes the estimate and prints the RMSE against the
truth (interpolated, as the summary does) and the filter's own sigma ``sqrt(mean tr
P_pos)``, beside the plan's predicted sigma. The estimate at an instant is predicted from
the newest detection received: the later they come, the further.

Measured (issue 11), the 48-UAV demo at the companions' nice 5 (three runs, one secured):
as flown, with the detections 72-94 ms old at the ground (p50), RMSE 1.31x, 1.51x and
1.65x the plan's prediction; the same detections at no latency 0.97x, 1.15x and 1.17x; at
40 ms 1.13x, 1.36x and 1.33x. At 24 UAVs (15 ms) 0.97x as flown, 0.85x at none; at 6 (7
ms) 0.93x and 0.91x. So at 48 the estimate's error above the prediction is the
detections' age, not their number or their fit. (At 24, +10 ms and +40 ms gave the flown
figure to the digit: the ground's 10 Hz estimates keep one phase against the sensors'
common 30 and 10 Hz schedule, so a latency changes the RMSE only when it moves an exposure
across an estimate's instant, and one run's RMSE is that of its phase of the schedule.)
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.missionlog import LogKind, read_log
from gcs.perception_summary import interp_truth, phase_windows
from gcs.planning.settings import CameraSettings
from gcs.tracking.fusion import DetectionTracker
from gcs.tracking.settings import FusionSettings
from infoswarm.domain.detection import Detection


def replay(feed: Sequence[tuple[float, Detection]], stamps: Sequence[float],
           truth: np.ndarray, settings: FusionSettings, camera: CameraSettings
           ) -> tuple[float, float]:
    """RMSE and the filter's sigma at ``stamps`` (truth there: ``truth``) with each
    detection of ``feed`` received at its time."""
    tracker = DetectionTracker(settings, camera)
    ordered = sorted(feed, key=lambda x: x[0])
    i, errors, traces = 0, [], []
    for k, s in enumerate(stamps):
        while i < len(ordered) and ordered[i][0] <= s:
            tracker.add(ordered[i][1], ordered[i][0])
            i += 1
        tracker.advance(s)
        est = tracker.estimate(s)
        if est is None:
            continue
        errors.append(est.position - truth[k])
        traces.append(float(np.trace(est.covariance[:3, :3])))
    if not errors:
        return math.nan, math.nan
    e = np.array(errors)
    return math.sqrt(float(np.mean(np.sum(e**2, axis=1)))), math.sqrt(float(np.mean(traces)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="a demo's output folder")
    ap.add_argument("--latencies-ms", type=float, nargs="+", default=[0.0, 10.0, 40.0, 80.0])
    args = ap.parse_args()
    ground = json.loads((args.out / "ground_settings.json").read_text())
    settings = FusionSettings(**ground["fusion"])
    camera = CameraSettings(**ground["plan"]["sensors"]["camera"])
    detections: list[tuple[float, Detection]] = []
    truth: list[tuple[float, np.ndarray]] = []
    stamps: list[float] = []
    phases: list[tuple[float, str]] = []
    predicted = None
    for r in read_log(args.out / "mission.jsonl"):
        b = r.body
        if r.kind is LogKind.DETECTION:
            detections.append((r.t, Detection.model_validate(b)))
        elif r.kind is LogKind.TRUTH:
            truth.append((float(b["stamp"]), np.asarray(b["position"], dtype=float)))
        elif r.kind is LogKind.TRACK and "position" in b:
            stamps.append(float(b["stamp"]))
        elif r.kind is LogKind.EVENT:
            phases.append((r.t, str(b["phase"])))
        elif r.kind is LogKind.PLAN:
            predicted = b.get("plan", b).get("figures", {}).get("predicted_sigma_m", predicted)
    windows = phase_windows(phases, "track")
    if not windows or len(truth) < 2 or not detections:
        raise SystemExit(f"{args.out}: no track phase, truth or detections in the log")
    truth.sort(key=lambda x: x[0])
    at = np.array([s for s in stamps if any(a <= s < b for a, b in windows)])
    p_true, inside = interp_truth(truth, at)
    at, p_true = at[inside], p_true[inside]
    ages = np.array([t - d.exposure_unix for t, d in detections])
    print(f"{len(detections)} detections, {1e3 * np.median(ages):.0f} ms old at the "
          f"ground (p50); {len(at)} estimates in the track phase; predicted sigma "
          + ("-" if predicted is None else f"{100 * predicted:.3f} cm"))
    print(f"{'received':>12} {'RMSE cm':>8} {'x pred':>7} {'filter sigma cm':>16}")

    def row(label: str, feed: Sequence[tuple[float, Detection]]) -> None:
        rmse, sigma = replay(feed, list(at), p_true, settings, camera)
        ratio = "-" if not predicted else f"{rmse / predicted:.2f}"
        print(f"{label:>12} {100 * rmse:>8.3f} {ratio:>7} {100 * sigma:>16.3f}", flush=True)

    row("as flown", detections)
    for ms in args.latencies_ms:
        row(f"+{ms:g} ms", [(d.exposure_unix + ms / 1e3, d) for _, d in detections])


if __name__ == "__main__":
    main()
