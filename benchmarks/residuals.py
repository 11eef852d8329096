"""How well each detection of a flown mission fits the truth: residuals against the sensor model.

    .venv/bin/python benchmarks/residuals.py out/demo/mission.jsonl [--shifts-ms -100 100 20]

For every detection the mission log holds (``detection`` records: the measurement and the
pose the companion gave it) and the simulator's target truth (``truth`` records,
extrapolated with their velocity), it evaluates the planner's own measurement function
(:mod:`gcs.planning.sensors`) at the truth and the detection's pose, and prints, per sensor
kind and component, the residuals' rms beside the model's sigma (``Q_cam``, ``Q_lidar``):
a residual larger than its sigma is an error the filter does not know of, which makes it
overconfident (NEES above its bound). It does so with the truth taken at the exposure and
``--shifts-ms`` away from it: a constant error in the stamps shows as a minimum away from
0, an error that varies from detection to detection as a minimum that stays high.
Residuals over 50 px or 1 m / 0.2 rad (a clutter detection, a swap) are left out and
counted.

Measured (issue 11), the demo at 24 and at 48 UAVs on the 2-core machine (one run each,
insecure): a camera's vertical residual is the model's 2.45 px at both, its horizontal one
3.1 px at 24 and 6.2 px at 48; a LiDAR's range and elevation are the model's at both, its
azimuth 2.6 and 3.8 mrad against 2.5. The excess is only in the directions a heading
error moves (about 1-1.4 mrad of heading per detection at 24, 3-4 at 48; the camera's
1372 px focal length makes 1 mrad 1.4 px), and the minimum over the shifts is at 0 to
-20 ms and broad: at 48 each detection's pose has a heading error of its own, not a shift
of the stamps common to all. Not yet found where it comes from. Not from the fixes a late
loop skips (the pose history took only each tick's newest fix): with every fix in the
history, the next 48-UAV run (a worse one: it never converged) gave 7.7 px and 4.4 mrad
(reverted: not shown to help).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py would shadow
# the package of that name.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

import numpy as np
import numpy.typing as npt

from gcs.missionlog import LogKind, read_log
from gcs.planning.sensors import (
    camera_measurement,
    camera_noise,
    lidar_measurement,
    lidar_noise,
    wrap_angle,
)
from gcs.planning.settings import CameraSettings, LidarSettings
from infoswarm.domain.detection import Detection
from protocol.messages import TargetEstimate

Array = npt.NDArray[np.float64]

OUTLIER = {"camera": np.array([50.0, 50.0]), "lidar": np.array([1.0, 0.2, 0.2])}
COMPONENTS = {"camera": ("u px", "v px"), "lidar": ("range m", "azimuth rad", "elevation rad")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", type=Path, help="a mission log (mission.jsonl)")
    ap.add_argument("--shifts-ms", type=float, nargs=3, default=[-100.0, 100.0, 20.0],
                    metavar=("FROM", "TO", "STEP"))
    args = ap.parse_args()
    truth: list[TargetEstimate] = []
    dets: dict[str, list[Detection]] = {"camera": [], "lidar": []}
    for rec in read_log(args.log):
        if rec.kind is LogKind.TRUTH:
            truth.append(TargetEstimate.model_validate(rec.body))
        elif rec.kind is LogKind.DETECTION:
            det = Detection.model_validate(rec.body)
            dets[det.measurement.kind].append(det)
    if not truth:
        sys.exit(f"{args.log}: no truth records (a mission flown against the simulator has them)")
    truth.sort(key=lambda e: e.stamp)
    ts = np.array([e.stamp for e in truth])
    tp, tv = np.array([e.position for e in truth]), np.array([e.velocity for e in truth])

    def target(t: Array) -> Array:
        i = np.clip(np.searchsorted(ts, t) - 1, 0, len(ts) - 1)
        out: Array = tp[i] + (t - ts[i])[:, None] * tv[i]
        return out

    cam, lidar = CameraSettings(), LidarSettings()
    sigma = {"camera": np.sqrt(np.diag(camera_noise(cam))),
             "lidar": np.sqrt(np.diag(lidar_noise(lidar)))}
    shifts = np.arange(args.shifts_ms[0], args.shifts_ms[1] + 1e-9, args.shifts_ms[2])
    for kind, found in dets.items():
        if not found:
            continue
        t = np.array([d.exposure_unix for d in found])
        pos = np.array([d.pose.position for d in found])
        yaw = np.array([d.pose.yaw_rad for d in found])
        z = np.array([d.measurement.vector() for d in found])
        names = COMPONENTS[kind]
        print(f"{kind}: {len(found)} detections; model sigma "
              + ", ".join(f"{n} {s:.4g}" for n, s in zip(names, sigma[kind], strict=True)))
        for shift in shifts:
            at = target(t + shift * 1e-3)
            if kind == "camera":
                r = z - camera_measurement(at, pos, yaw, cam)
            else:
                r = z - lidar_measurement(at, pos, yaw)
                r[:, 1] = wrap_angle(r[:, 1])
            ok = np.all(np.abs(r) < OUTLIER[kind], axis=1)
            rms = np.sqrt(np.mean(r[ok] ** 2, axis=0))
            print(f"  truth {shift:+6.0f} ms from the exposure: rms "
                  + ", ".join(f"{n} {v:.4g}" for n, v in zip(names, rms, strict=True))
                  + f"  ({(~ok).sum()} left out)")


if __name__ == "__main__":
    main()
