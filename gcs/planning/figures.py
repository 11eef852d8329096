"""Figures of merit of one formation: log det F, J, Gamma, SINR (planned and under fading)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.comms import FadingFigures, adjacency, fading_sinr, plan_sinr
from gcs.planning.coverage import fine_directions, gamma, gamma_of, per_direction, sensor_fov
from gcs.planning.sensors import CAMERA, LIDAR, Array, fisher, logdet, prior_information
from gcs.planning.sensors import whitened_jacobians as jacobians
from gcs.planning.settings import PlanSettings


@dataclass(frozen=True)
class FormationFigures:
    n_camera: int
    n_lidar: int
    logdet_f: float
    objective_j: float
    gamma: float
    """Gamma on the paper's N = 36 directions (its table)"""
    gamma_fine: float
    """Gamma on N_fine cell-centred directions (resolution-independent; what Alg. 2 uses)"""
    sinr_mean_db: float
    sinr_min_db: float
    floor_met: bool
    fading: FadingFigures
    phi: tuple[float, ...]
    """coverage intensity per direction (the rose)"""

    @property
    def sensors(self) -> str:
        return f"{self.n_lidar}L+{self.n_camera}C"


def sensor_costs(sensor: npt.NDArray[np.int8], s: PlanSettings) -> float:
    cam, lid = s.sensors.camera, s.sensors.lidar
    w1, w2 = s.allocation.w_comm, s.allocation.w_sensor
    per = np.where(sensor == LIDAR, w1 * lid.comm_cost + w2 * lid.hardware_cost,
                   w1 * cam.comm_cost + w2 * cam.hardware_cost)
    return float(per.sum())


def formation_logdet(r: Array, sensor: npt.NDArray[np.int8], s: PlanSettings) -> float:
    """log det (F0 + sum_i F_i) of UAVs at offsets ``r`` facing the target."""
    f = prior_information(s.prior.sigma_m) + fisher(
        jacobians(r, sensor, s.sensors.camera, s.sensors.lidar)).sum(axis=0)
    return float(logdet(f))


def formation_figures(r: Array, sensor: npt.NDArray[np.int8], s: PlanSettings,
                      rng: np.random.Generator) -> FormationFigures:
    ld = formation_logdet(r, sensor, s)
    hfov, reach = sensor_fov(sensor, s)
    phi = per_direction(r, hfov, reach, s.coverage)
    adj = adjacency(r[None])[0]
    links = plan_sinr(r, adj, s.comms)
    return FormationFigures(
        n_camera=int(np.sum(sensor == CAMERA)), n_lidar=int(np.sum(sensor == LIDAR)),
        logdet_f=ld, objective_j=ld - sensor_costs(sensor, s), gamma=float(gamma_of(phi)),
        gamma_fine=float(gamma(r, hfov, reach, s.coverage, fine_directions(s.coverage))),
        sinr_mean_db=links.mean_db, sinr_min_db=links.min_db, floor_met=links.floor_met,
        fading=fading_sinr(r, adj, s.comms, rng), phi=tuple(float(x) for x in phi),
    )


def mean_figures(items: list[FormationFigures]) -> FormationFigures:
    """Average of several formations' figures (the hemispherical baseline's row)."""
    def avg(get: str) -> float:
        return float(np.mean([getattr(f, get) for f in items]))
    fade = FadingFigures(float(np.mean([f.fading.mean_db for f in items])),
                         float(np.mean([f.fading.min_db for f in items])),
                         float(np.mean([f.fading.outage for f in items])))
    return FormationFigures(
        n_camera=items[0].n_camera, n_lidar=items[0].n_lidar, logdet_f=avg("logdet_f"),
        objective_j=avg("objective_j"), gamma=avg("gamma"), gamma_fine=avg("gamma_fine"),
        sinr_mean_db=avg("sinr_mean_db"),
        sinr_min_db=avg("sinr_min_db"), floor_met=all(f.floor_met for f in items),
        fading=fade, phi=tuple(np.mean([f.phi for f in items], axis=0).tolist()),
    )
