"""FOV coverage Gamma (paper eqs. quality_intensity .. comprehensive_gamma).

``N`` azimuth directions ``n_k``; UAV i covers direction k with intensity
``q(i, k) = exp(-phi^2 / (2 sigma^2)) d_ref^2 / d^2`` when ``phi <= gamma_i / 2`` and
``d <= d_max,i`` (else 0), ``phi`` the angle between ``n_k`` and the horizontal part of
``r_i``. ``Phi_k = sum_i q(i, k)``; ``Gamma = xi mean_k Phi_k`` with the blind-spot
multiplier ``xi = 1 - #{k: Phi_k = 0} / N``. Batched over formations: ``r`` is
``(..., M, 3)``.

Two direction sets (spec "The perception loop", coverage on a resolution-independent
measure):

- the paper's, ``N = coverage.directions`` (36) at ``phi_k = 2 pi k / N``, for its table;
- the fine one, ``N_fine = coverage.fine_directions`` (3600) at the cell centres
  ``phi_k = 2 pi (k + 1/2) / N``: the same formula as a midpoint quadrature of the
  continuous limit. The paper's grid puts directions on multiples of 10 deg, so a UAV whose
  field-of-view edge (azimuth +- 25 deg) lands on a multiple of 10 deg counts one direction
  more than one that does not, which is worth 10% of a 6-UAV Gamma and was the whole of the
  old refinement's gain; on cell centres an arc of length L holds L / (2 pi / N) directions
  (to within one), and every formation on the planner's 5 deg pools holds exactly that.

:func:`continuous_gamma` is the exact continuous limit (arc union and the closed-form
integral of q), an independent implementation for the tests and the report.

Alg. 2, the refinement and the recommendation use :func:`search_directions` (the fine set
unless ``coverage.optimise_on = "paper"``). A direction set's evaluation reduces to what
every UAV contributes: a bitmask of the directions it covers and its summed intensity
(:func:`footprints`), so that ``Gamma = (covered / N) (sum of totals / N)`` of a formation
is an OR and a sum over its UAVs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import LIDAR, Array
from gcs.planning.settings import CoverageSettings, PlanSettings

Words = npt.NDArray[np.uint64]
CHUNK_CELLS = 4_000_000  # at most this many (UAV, direction) floats at once in footprints


@dataclass(frozen=True)
class Directions:
    """An evaluation direction set: ``n`` azimuths, on ``2 pi k / n`` or cell centres."""

    n: int
    centred: bool = False

    def azimuths(self) -> Array:
        return 2 * np.pi * (np.arange(self.n) + (0.5 if self.centred else 0.0)) / self.n

    @property
    def words(self) -> int:
        return -(-self.n // 64)


def paper_directions(cov: CoverageSettings) -> Directions:
    return Directions(cov.directions)


def fine_directions(cov: CoverageSettings) -> Directions:
    return Directions(cov.fine_directions, centred=True)


def search_directions(cov: CoverageSettings) -> Directions:
    """The set Alg. 2, the refinement and the recommendation optimise on."""
    return fine_directions(cov) if cov.optimise_on == "fine" else paper_directions(cov)


def directions(n: int) -> Array:
    """Azimuths of the paper's N evaluation directions, radians."""
    return Directions(n).azimuths()


def sensor_fov(sensor: npt.NDArray[np.int8], s: PlanSettings) -> tuple[Array, Array]:
    """Horizontal FOV (radians) and range (m) of each UAV's sensor."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    is_lidar = sensor == LIDAR
    hfov = np.radians(np.where(is_lidar, lid.hfov_deg, cam.hfov_deg))
    reach = np.where(is_lidar, lid.range_max_m, cam.range_max_m)
    return hfov, reach


def intensity(r: Array, hfov: Array, reach: Array, cov: CoverageSettings,
              dirs: Directions | None = None) -> Array:
    """q(i, k), shape ``(..., M, N)``; ``dirs`` defaults to the paper's."""
    grid = (dirs or paper_directions(cov)).azimuths()
    az = np.arctan2(r[..., 1], r[..., 0])[..., None]
    dev = np.abs(np.mod(grid - az + np.pi, 2 * np.pi) - np.pi)
    d2 = np.sum(r**2, axis=-1)[..., None]
    sigma = np.radians(cov.sigma_deg)
    q = np.exp(-(dev**2) / (2 * sigma**2)) * cov.d_ref_m**2 / d2
    inside = (dev <= hfov[..., None] / 2 + 1e-9) & (d2 <= reach[..., None] ** 2 + 1e-9)
    return np.where(inside, q, 0.0)


def per_direction(r: Array, hfov: Array, reach: Array, cov: CoverageSettings,
                  dirs: Directions | None = None) -> Array:
    """Phi_k, the summed intensity per direction, ``(..., N)`` (the coverage rose)."""
    out: Array = intensity(r, hfov, reach, cov, dirs).sum(axis=-2)
    return out


def gamma_of(phi: Array) -> Array:
    """Gamma from the per-direction intensities ``(..., N)``."""
    xi = 1.0 - np.mean(phi <= 0.0, axis=-1)
    out: Array = xi * phi.mean(axis=-1)
    return out


def gamma(r: Array, hfov: Array, reach: Array, cov: CoverageSettings,
          dirs: Directions | None = None) -> Array:
    """Gamma of each formation, shape ``(...)``; ``dirs`` defaults to the paper's."""
    return gamma_of(per_direction(r, hfov, reach, cov, dirs))


def pack_bits(lit: npt.NDArray[np.bool_]) -> Words:
    """Boolean rows ``(n, N)`` as bitmasks ``(n, W)`` of W 64-bit words."""
    n, size = lit.shape
    words = -(-size // 64)
    padded = np.zeros((n, 64 * words), dtype=np.uint8)
    padded[:, :size] = lit
    out: Words = np.packbits(padded, axis=1, bitorder="little").view(np.uint64)
    return out


def footprints(r: Array, hfov: Array, reach: Array, cov: CoverageSettings,
               dirs: Directions) -> tuple[Words, Array]:
    """What each of ``n`` UAVs (``r`` ``(n, 3)``) contributes to Gamma on ``dirs``: the
    bitmask ``(n, W)`` of the directions it covers and its summed intensity ``(n,)``.
    Computed in chunks, so a refinement pool of thousands of candidates on 3600
    directions never holds more than ``CHUNK_CELLS`` floats."""
    # q depends on the azimuth, the distance and the sensor only: candidates of a pool that
    # differ in elevation alone (same |r|) share one footprint, computed once
    key = np.stack([np.arctan2(r[:, 1], r[:, 0]), np.sum(r**2, axis=1), hfov, reach], axis=1)
    uniq, inverse = np.unique(np.round(key, 12), axis=0, return_inverse=True)
    first = np.zeros(uniq.shape[0], dtype=np.int64)
    first[inverse[::-1]] = np.arange(r.shape[0])[::-1]  # a representative of each
    n = first.size
    bits = np.zeros((n, dirs.words), dtype=np.uint64)
    total = np.zeros(n)
    step = max(1, CHUNK_CELLS // dirs.n)
    for a in range(0, n, step):
        rows = first[a:a + step]
        q = intensity(r[rows], hfov[rows], reach[rows], cov, dirs)
        bits[a:a + step] = pack_bits(q > 0)
        total[a:a + step] = q.sum(axis=1)
    inverse = inverse.reshape(-1)
    return bits[inverse], total[inverse]


def gamma_from(covered: npt.NDArray[np.int64] | Array, total: Array, n: int) -> Array:
    """Gamma from the count of covered directions and the summed intensity."""
    out: Array = (np.asarray(covered, dtype=np.float64) / n) * (
        np.asarray(total, dtype=np.float64) / n)
    return out


def popcount(words: Words) -> npt.NDArray[np.int64]:
    """Set bits of each row of ``(..., W)`` bitmasks."""
    out: npt.NDArray[np.int64] = np.bitwise_count(words).sum(axis=-1, dtype=np.int64)
    return out


def continuous_gamma(r: Array, hfov: Array, reach: Array, cov: CoverageSettings) -> float:
    """The continuous limit of Gamma for one formation ``(M, 3)``: the covered fraction of
    the circle (the union of the in-range UAVs' arcs ``az_i +- gamma_i / 2``) times the
    mean intensity, ``sum_i (d_ref / d_i)^2 sigma sqrt(2 pi) erf(gamma_i / (2 sqrt 2
    sigma)) / (2 pi)``."""
    sigma = math.radians(cov.sigma_deg)
    d = np.linalg.norm(r, axis=1)
    live = d <= reach + 1e-9
    half = np.minimum(hfov / 2, np.pi)
    mean = float(np.sum(np.where(live, (cov.d_ref_m / d) ** 2 * sigma * math.sqrt(2 * math.pi)
                                 * np.vectorize(math.erf)(half / (math.sqrt(2) * sigma)),
                                 0.0))) / (2 * math.pi)
    az = np.arctan2(r[:, 1], r[:, 0])
    pieces: list[tuple[float, float]] = []
    for a, h, ok in zip(az, half, live, strict=True):
        if not ok:
            continue
        if h >= math.pi:
            pieces.append((0.0, 2 * math.pi))
            continue
        start = float(np.mod(a - h, 2 * np.pi))
        end = start + 2 * float(h)
        pieces += [(start, min(end, 2 * math.pi))]
        if end > 2 * math.pi:  # the arc crosses azimuth 0: its tail from 0
            pieces.append((0.0, end - 2 * math.pi))
    covered, reach_to = 0.0, -math.inf
    for a, b in sorted(pieces):
        if a > reach_to:
            covered += b - a
        elif b > reach_to:
            covered += b - reach_to
        reach_to = max(reach_to, b)
    return min(covered, 2 * math.pi) / (2 * math.pi) * mean
