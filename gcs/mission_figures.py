"""Pictures of a flown mission, from its log: 3D trajectories and slot error over time.

Cameras and LiDARs are told apart as in the paper's figures: LiDAR UAVs solid lines and
triangles, camera UAVs dashed lines and circles; the target's estimated path in purple.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gcs.summary import Flight

EACH_UAV_UP_TO = 12
"""Up to this many UAVs each gets its label and legend entry; above, the slot errors show
the swarm's median and worst over faint lines per UAV (readable at 48)."""
STYLE = {"lidar": ("-", "^", "tab:green"), "camera": ("--", "o", "tab:blue")}


def draw_trajectories(f: Flight, path: Path) -> None:
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    for uid, seq in sorted(f.states.items()):
        if not seq:
            continue
        p = np.array([s[1] for s in seq])
        line, marker, colour = STYLE.get(f.sensors.get(uid, "camera"), STYLE["camera"])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], line, color=colour, lw=1.0)
        ax.scatter(*p[0], marker="o", facecolors="none", edgecolors=colour, s=25)
        ax.scatter(*p[-1], marker=marker, color=colour, s=30)
        if len(f.states) <= EACH_UAV_UP_TO:
            ax.text(*p[-1], f" {uid}", fontsize=7)
    if f.targets:
        t = np.array([tr[1] for tr in f.targets])
        ax.plot(t[:, 0], t[:, 1], t[:, 2], ":", color="purple", lw=1.5, label="target estimate")
        ax.scatter(*t[0], marker="*", color="purple", s=80)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title("Trajectories (LiDAR solid, camera dashed)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_slot_errors(f: Flight, path: Path, tolerance_m: float) -> None:
    times, errors, ids = f.slot_errors()
    fig, ax = plt.subplots(figsize=(8, 4))
    t0 = f.t0 or 0.0
    many = len(ids) > EACH_UAV_UP_TO
    for k, uid in enumerate(ids):
        line = STYLE.get(f.sensors.get(uid, "camera"), STYLE["camera"])[0]
        if many:  # each UAV faint, the swarm's median and worst on top
            ax.plot(times - t0, np.maximum(errors[:, k], 1e-2), line, lw=0.5, color="0.7")
        else:
            ax.plot(times - t0, np.maximum(errors[:, k], 1e-2), line, lw=1.0,
                    color=f"C{k % 10}", label=f"UAV {uid} ({f.sensors[uid]})")
    if many and len(ids):
        with np.errstate(all="ignore"):
            ax.plot(times - t0, np.maximum(np.nanmedian(errors, axis=1), 1e-2), color="C0",
                    lw=1.5, label=f"median of {len(ids)} UAVs")
            ax.plot(times - t0, np.maximum(np.nanmax(errors, axis=1), 1e-2), color="C3",
                    lw=1.5, label="worst UAV")
    ax.axhline(tolerance_m, color="grey", lw=0.8, ls=":", label=f"{tolerance_m} m")
    for t, phase, _ in f.phases:
        if phase in ("formation", "track", "land"):
            ax.axvline(t - t0, color="k", lw=0.5, alpha=0.4)
            ax.text(t - t0, ax.get_ylim()[1] * 0.95, f" {phase}", fontsize=7, va="top")
    ax.set_yscale("log")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("slot error (m)")
    ax.set_title("Formation error over time")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
