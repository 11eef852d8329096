"""FOV coverage Gamma (paper eqs. quality_intensity .. comprehensive_gamma).

``N`` azimuth directions ``n_k``; UAV i covers direction k with intensity
``q(i, k) = exp(-phi^2 / (2 sigma^2)) d_ref^2 / d^2`` when ``phi <= gamma_i / 2`` and
``d <= d_max,i`` (else 0), ``phi`` the angle between ``n_k`` and the horizontal part of
``r_i``. ``Phi_k = sum_i q(i, k)``; ``Gamma = xi mean_k Phi_k`` with the blind-spot
multiplier ``xi = 1 - #{k: Phi_k = 0} / N``. Batched over formations: ``r`` is
``(..., M, 3)``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import LIDAR, Array
from gcs.planning.settings import CoverageSettings, PlanSettings


def directions(n: int) -> Array:
    """Azimuths of the N evaluation directions, radians."""
    return 2 * np.pi * np.arange(n) / n


def sensor_fov(sensor: npt.NDArray[np.int8], s: PlanSettings) -> tuple[Array, Array]:
    """Horizontal FOV (radians) and range (m) of each UAV's sensor."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    is_lidar = sensor == LIDAR
    hfov = np.radians(np.where(is_lidar, lid.hfov_deg, cam.hfov_deg))
    reach = np.where(is_lidar, lid.range_max_m, cam.range_max_m)
    return hfov, reach


def intensity(r: Array, hfov: Array, reach: Array, cov: CoverageSettings) -> Array:
    """q(i, k), shape ``(..., M, N)``."""
    az = np.arctan2(r[..., 1], r[..., 0])[..., None]
    dev = np.abs(np.angle(np.exp(1j * (directions(cov.directions) - az))))
    d2 = np.sum(r**2, axis=-1)[..., None]
    sigma = np.radians(cov.sigma_deg)
    q = np.exp(-(dev**2) / (2 * sigma**2)) * cov.d_ref_m**2 / d2
    inside = (dev <= hfov[..., None] / 2 + 1e-9) & (d2 <= reach[..., None] ** 2 + 1e-9)
    return np.where(inside, q, 0.0)


def per_direction(r: Array, hfov: Array, reach: Array, cov: CoverageSettings) -> Array:
    """Phi_k, the summed intensity per direction, ``(..., N)`` (the coverage rose)."""
    out: Array = intensity(r, hfov, reach, cov).sum(axis=-2)
    return out


def gamma_of(phi: Array) -> Array:
    """Gamma from the per-direction intensities ``(..., N)``."""
    xi = 1.0 - np.mean(phi <= 0.0, axis=-1)
    out: Array = xi * phi.mean(axis=-1)
    return out


def gamma(r: Array, hfov: Array, reach: Array, cov: CoverageSettings) -> Array:
    """Gamma of each formation, shape ``(...)``."""
    return gamma_of(per_direction(r, hfov, reach, cov))
