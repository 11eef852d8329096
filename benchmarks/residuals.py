"""How well each detection of a flown mission fits the truth: residuals against the sensor model.

    .venv/bin/python benchmarks/residuals.py out/demo/mission.jsonl [--shifts-ms -100 100 20]
        [--exposures out/demo/exposures.csv]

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

With ``--exposures`` (the mock's log of every exposure's true pose: ``infoswarm mock
--exposure-log``, ``benchmarks/demo.py --exposure-log``) it also matches each detection to
its exposure and prints the error of the pose the companion gave it (position, heading,
and the time shift of the history that a heading error of that size would mean, from the
true yaw rate), and the residuals once more with the true pose: at the model's sigma when
the pose is what is wrong.

Measured (issue 11), the demo at 24 and at 48 UAVs on the 2-core machine (one run each,
insecure): a camera's vertical residual was the model's 2.45 px at both, its horizontal one
3.1 px at 24 and 6.2-8.4 px at 48; a LiDAR's range and elevation the model's at both, its
azimuth 2.6 and 3.8-4.9 mrad against 2.5. With ``--exposures`` the cause showed: with the
true pose every residual is the model's, and the poses' heading was 7.2-7.5 mrad rms off,
that of 20-40 ms before the exposure. The mock, always behind at 48, ran its late steps one
by one, so every message arrived tens of ms after its stamp, and the companions' boot clock
took that for link latency. A late step now catches up at once (``sim_bridge.mock.fleet``):
2.0 mrad, 3.5-3.6 px. The rest was the fixes a late tick skips (the pose history takes
only each tick's newest): with every fix in it, 0.57-0.73 mrad, 2.57-2.61 px, LiDAR azimuth
2.48-2.52 mrad (two 48-UAV runs each, alternated), but with neighbour-stale failsafes at 48
for a cause not found, so it is not in (docs/perception.md).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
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
    ap.add_argument("--exposures", type=Path, default=None, metavar="CSV",
                    help="the mock's exposure log (true poses), to measure the poses' error")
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
    exposures = None if args.exposures is None else np.loadtxt(
        args.exposures, delimiter=",", skiprows=1, ndmin=2)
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
            print(f"  truth {shift:+6.0f} ms from the exposure: "
                  + residuals(kind, z, target(t + shift * 1e-3), pos, yaw, cam))
        if exposures is not None:
            uav = np.array([d.uav_id for d in found])
            pose_errors(kind, t, uav, pos, yaw, z, target, exposures, cam)


def residuals(kind: str, z: Array, at: Array, pos: Array, yaw: Array,
              cam: CameraSettings) -> str:
    """The rms of ``z`` against the model at target ``at`` seen from ``pos``, ``yaw``, per
    component, outliers left out and counted: a line's text."""
    if kind == "camera":
        r = z - camera_measurement(at, pos, yaw, cam)
    else:
        r = z - lidar_measurement(at, pos, yaw)
        r[:, 1] = wrap_angle(r[:, 1])
    ok = np.all(np.abs(r) < OUTLIER[kind], axis=1)
    rms = np.sqrt(np.mean(r[ok] ** 2, axis=0))
    return ("rms " + ", ".join(f"{n} {v:.4g}" for n, v in zip(COMPONENTS[kind], rms, strict=True))
            + f"  ({(~ok).sum()} left out)")


def pose_errors(kind: str, t_det: Array, uav: Array, pos_det: Array, yaw_det: Array, z: Array,
                target: Callable[[Array], Array], exposures: Array, cam: CameraSettings) -> None:
    """Each detection's pose against the true pose of its exposure (the nearest one of its
    vehicle within 5 ms), and the residuals with the true pose."""
    idx = np.full(len(t_det), -1)
    rate = np.full(len(t_det), np.nan)  # the true yaw rate about the exposure, rad/s
    for vehicle in np.unique(uav):
        rows = np.flatnonzero(exposures[:, 1] == vehicle)
        if len(rows) < 2:
            continue
        te = exposures[rows, 0]
        mine = np.flatnonzero(uav == vehicle)
        j = np.clip(np.searchsorted(te, t_det[mine]), 1, len(te) - 1)
        j -= np.abs(te[j - 1] - t_det[mine]) < np.abs(te[j] - t_det[mine])
        near = np.abs(te[j] - t_det[mine]) < 5e-3
        idx[mine[near]] = rows[j[near]]
        lo, hi = np.maximum(j - 1, 0), np.minimum(j + 1, len(te) - 1)
        dyaw = wrap_angle(exposures[rows[hi], 5] - exposures[rows[lo], 5])
        rate[mine] = dyaw / np.maximum(te[hi] - te[lo], 1e-6)
    ok = idx >= 0
    print(f"  poses: {ok.sum()} of {len(t_det)} detections matched to an exposure")
    if not ok.any():
        return
    true = exposures[idx[ok]]
    dt = t_det[ok] - true[:, 0]
    dp = pos_det[ok] - true[:, 2:5]
    dyaw = wrap_angle(yaw_det[ok] - true[:, 5])
    w = rate[ok]
    # the shift s of the pose's time that best explains the heading error: dyaw ~ -w s
    moving = np.abs(w) > 0.01
    shift = float(-np.sum(dyaw[moving] * w[moving]) / np.sum(w[moving] ** 2)) if moving.any() \
        else float("nan")
    explained = 1.0 - float(np.mean((dyaw[moving] + w[moving] * shift) ** 2)
                            / np.mean(dyaw[moving] ** 2)) if moving.any() else float("nan")
    print(f"    stamp - exposure: median {1e3 * np.median(dt):+.3f} ms, "
          f"max |.| {1e3 * np.max(np.abs(dt)):.3f} ms")
    print("    position error rms: " + ", ".join(
        f"{n} {v:.3f} m" for n, v in zip(("east", "north", "up"),
                                          np.sqrt(np.mean(dp ** 2, axis=0)), strict=True)))
    print(f"    heading error: rms {1e3 * np.sqrt(np.mean(dyaw ** 2)):.2f} mrad, mean "
          f"{1e3 * np.mean(dyaw):+.2f} mrad, p99 |.| {1e3 * np.quantile(np.abs(dyaw), 0.99):.2f}"
          f" mrad; true yaw rate rms {np.sqrt(np.mean(w ** 2)):.3f} rad/s")
    print(f"    as a time shift of the pose: {1e3 * shift:+.1f} ms explains "
          f"{100 * explained:.0f} % of the heading error's square ({moving.sum()} turning)")
    print("    with the true pose: "
          + residuals(kind, z[ok], target(true[:, 0]), true[:, 2:5], true[:, 5], cam))


if __name__ == "__main__":
    main()
