"""The candidate set V: target-centred grid points, each offered with a camera and a LiDAR.

A candidate is a (grid point, sensor) pair that the sensor can use: the target lies inside
its field of view (with pitch 0 and the yaw facing the target, that is ``|el| <= VFOV/2``;
the horizontal FOV always holds) and inside its range (spec constraints C2-C4). Everything
the allocation needs per candidate is computed once here, as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import CAMERA, LIDAR, Array, fisher, whitened_jacobians
from gcs.planning.settings import GridSettings, PlanSettings


def spherical_to_enu(d: Array, az: Array, el: Array) -> Array:
    """Offsets ``d [cos el cos az, cos el sin az, sin el]``, shape ``(n, 3)`` (radians)."""
    return np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az),
                     d * np.sin(el)], axis=-1)


@dataclass(frozen=True)
class CandidateSet:
    """Candidates of V as parallel arrays (length n)."""

    r: Array
    """offset from the target, ENU metres, (n, 3)"""
    sensor: npt.NDArray[np.int8]
    """CAMERA or LIDAR, (n,)"""
    point: npt.NDArray[np.int64]
    """grid point index: two candidates with the same point are the same place, (n,)"""
    cost: Array
    """w1 E_comm + w2 C_sensor of each candidate, (n,)"""
    a: Array
    """whitened Jacobian Q^-1/2 O padded to 3 rows, (n, 3, 3)"""
    f: Array
    """per-candidate FIM, (n, 3, 3)"""

    @property
    def size(self) -> int:
        return int(self.sensor.shape[0])


def grid_points(g: GridSettings) -> Array:
    """The grid of offsets (without sensors), shape (p, 3)."""
    d = np.arange(g.d_min_m, g.d_max_m + 1e-9 * g.d_max_m, g.d_step_m)
    n_az = max(1, round(360.0 / g.az_step_deg))
    az = np.radians(np.arange(n_az) * g.az_step_deg)
    az = az[az < 2 * np.pi - 1e-9]
    el = np.arange(g.el_min_deg, g.el_max_deg + 1e-9, g.el_step_deg)
    dd, aa, ee = np.meshgrid(d, az, np.radians(el), indexing="ij")
    return spherical_to_enu(dd.ravel(), aa.ravel(), ee.ravel())


def benchmark_points(n_az: int = 36, n_el: int = 19, d_m: float = 10.0,
                     el_max_deg: float = 20.0) -> Array:
    """The spec's benchmark grid: d = 10 m, 36 azimuths x 19 elevations in [-20, 20] deg.

    With both sensors this is |V| = 1368 (the paper's runtime row). Other sizes scale it.
    """
    az = np.radians(np.arange(n_az) * 360.0 / n_az)
    el = np.radians(np.linspace(-el_max_deg, el_max_deg, n_el))
    aa, ee = np.meshgrid(az, el, indexing="ij")
    return spherical_to_enu(np.full(aa.size, d_m), aa.ravel(), ee.ravel())


def candidates(points: Array, s: PlanSettings) -> CandidateSet:
    """Offer each point with each sensor that can use it; drop what no sensor can use."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    w1, w2 = s.allocation.w_comm, s.allocation.w_sensor
    d = np.linalg.norm(points, axis=1)
    el = np.degrees(np.arcsin(np.clip(points[:, 2] / d, -1.0, 1.0)))
    rows_r, rows_sensor, rows_point, rows_cost = [], [], [], []
    for code, vfov, reach, cost, cap in (
        (CAMERA, cam.vfov_deg, cam.range_max_m, w1 * cam.comm_cost + w2 * cam.hardware_cost,
         cam.fleet_max),
        (LIDAR, lid.vfov_deg, lid.range_max_m, w1 * lid.comm_cost + w2 * lid.hardware_cost,
         lid.fleet_max),
    ):
        if cap == 0:
            continue
        half = vfov / 2 - s.grid.fov_margin_deg
        ok = (np.abs(el) <= half + 1e-9) & (d <= reach + 1e-9) & (d > 0)
        idx = np.flatnonzero(ok)
        rows_r.append(points[idx])
        rows_sensor.append(np.full(idx.size, code, dtype=np.int8))
        rows_point.append(idx.astype(np.int64))
        rows_cost.append(np.full(idx.size, cost))
    r = np.concatenate(rows_r) if rows_r else np.zeros((0, 3))
    sensor = np.concatenate(rows_sensor) if rows_sensor else np.zeros(0, np.int8)
    a = whitened_jacobians(r, sensor, cam, lid)
    return CandidateSet(r=r, sensor=sensor, point=np.concatenate(rows_point),
                        cost=np.concatenate(rows_cost), a=a, f=fisher(a))


def default_candidates(s: PlanSettings, above_only: bool = False) -> CandidateSet:
    """V from the settings' grid; ``above_only`` keeps el >= 0 (ground targets)."""
    pts = grid_points(s.grid)
    if above_only:
        pts = pts[pts[:, 2] >= -1e-9]
    return candidates(pts, s)
