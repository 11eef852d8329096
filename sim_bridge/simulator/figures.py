"""Pictures of one run, as in the paper's Fig. "trajectory" and "position error evolution".

LiDAR UAVs blue, camera UAVs orange (paper Fig. 3D trajectories); in the error plots LiDAR
lines are solid and camera lines dashed (paper Fig. "3D position error evolution").
Matplotlib with the Agg backend: files only, no screen.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from infoswarm.domain.plan import Sensor
from sim_bridge.simulator.metrics import position_errors
from sim_bridge.simulator.swarm import SimResult

COLOUR = {Sensor.LIDAR: "tab:blue", Sensor.CAMERA: "tab:orange"}
STYLE = {Sensor.LIDAR: "-", Sensor.CAMERA: "--"}


def trajectories_png(r: SimResult, title: str, path: Path) -> None:
    fig = trajectories_figure(r, title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def errors_png(r: SimResult, title: str, path: Path) -> None:
    fig = errors_figure(r, title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trajectories_figure(r: SimResult, title: str) -> Figure:
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*r.target_p.T, ":", color="purple", label="target")
    ax.scatter(*r.target_p[0], marker="*", s=120, color="purple")
    ax.scatter(*r.target_p[-1], marker="D", s=50, color="purple")
    final_slots = r.target_p[-1] + r.offsets
    for i, j in r.edges:
        ax.plot(*np.stack([final_slots[i], final_slots[j]]).T, color="0.7", lw=0.8)
    for k, sensor in enumerate(r.sensors):
        c = COLOUR[sensor]
        ax.plot(*r.p[:, k].T, color=c, lw=1.2)
        ax.scatter(*r.p[0, k], marker="o", color=c, s=25)
        ax.scatter(*r.p[-1, k], marker="s", color=c, s=30)
        ax.text(*r.p[-1, k], f" {k + 1}", fontsize=8)
    span = np.ptp(np.concatenate([r.p.reshape(-1, 3), r.target_p]), axis=0)
    ax.set_box_aspect((span[0], span[1], max(span[2], 0.25 * max(span[0], span[1]))))
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def errors_figure(r: SimResult, title: str) -> Figure:
    """X, Y, Z error of every UAV over time: LiDARs solid, cameras dashed."""
    err = position_errors(r)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for axis, ax in enumerate(axes):
        for k, sensor in enumerate(r.sensors):
            label = f"UAV {k + 1} ({sensor.value})" if axis == 0 else None
            ax.plot(r.t, err[:, k, axis], STYLE[sensor], color=f"C{k}", lw=1.0, label=label)
        ax.set_ylabel(f"{'XYZ'[axis]} error (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig
