"""The plan report's Monte Carlo section: every formation of the report, single-scanned.

Formations (issue 9): Alg. 1, Alg. 2 (sector, exact, ground), the uniform enclosure, the
refined formation, each of the hemispherical draws, and Alg. 1 restricted to cameras only
and to LiDARs only. :func:`scan_report` runs :func:`gcs.planning.montecarlo.scan_check` on
them and, with ``robustness``, again with another seed, with twice the scans and with a
Gauss-Newton tolerance 10^4 times tighter, to show the figures are not an artefact of one
run (each change should move them by no more than their Monte Carlo noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planning.baselines import single_modality
from gcs.planning.grid import default_candidates
from gcs.planning.montecarlo import (
    Claim,
    Ranking,
    Robustness,
    ScanFigures,
    Subject,
    claim,
    ranking,
    robustness,
    scan_check,
)
from gcs.planning.planner import VARIANTS, PlanningResult, limits_of
from gcs.planning.sensors import CAMERA, LIDAR, prior_information
from gcs.planning.settings import PlanSettings

HEMI = "hemispherical"
SINGLE = {"camera_only": CAMERA, "lidar_only": LIDAR}


@dataclass(frozen=True)
class ScanReport:
    rows: tuple[ScanFigures, ...]
    ranking: Ranking
    claim: Claim
    robustness: tuple[Robustness, ...]

    def row(self, name: str) -> ScanFigures:
        return next(r for r in self.rows if r.name == name)

    @property
    def draws(self) -> tuple[ScanFigures, ...]:
        return tuple(r for r in self.rows if r.name.startswith(HEMI))


def subjects_of(result: PlanningResult) -> list[Subject]:
    """Every formation the report names, the hemispherical draws as ``hemispherical_NNN``."""
    s = result.settings
    out = [Subject(k, result.formations[k].r, result.formations[k].sensor) for k in VARIANTS]
    v = default_candidates(s)
    f0 = prior_information(s.prior.sigma_m)
    for name, sensor in SINGLE.items():
        alloc = single_modality(v, f0, limits_of(s), sensor, s.allocation.threshold)
        idx = np.array(alloc.chosen, dtype=np.int64)
        if idx.size:
            out.append(Subject(name, v.r[idx], v.sensor[idx]))
    sensors = result.formations["alg1"].sensor
    out += [Subject(f"{HEMI}_{i:03d}", r, sensors) for i, r in enumerate(result.draws)]
    return out


def scan_report(result: PlanningResult, robust: bool = False) -> ScanReport:
    s = result.settings
    subjects = subjects_of(result)
    rows = scan_check(subjects, s)
    planned = result.plan.variant

    def summary(rs: list[ScanFigures]) -> Claim:
        return claim(next(r for r in rs if r.name == planned),
                     [r for r in rs if r.name.startswith(HEMI)])

    checks: list[Robustness] = []
    if robust:
        c = s.scan_check
        for change, other in (
            (f"seed {c.seed} -> {c.seed + 1}", c.model_copy(update={"seed": c.seed + 1})),
            (f"scans {c.scans} -> {2 * c.scans}", c.model_copy(update={"scans": 2 * c.scans})),
            (f"tolerance {c.tolerance:g} -> {c.tolerance * 1e-4:g}",
             c.model_copy(update={"tolerance": c.tolerance * 1e-4})),
        ):
            checks.append(robustness(change, rows, scan_check(subjects, s, other), planned,
                                     HEMI))
    return ScanReport(tuple(rows), ranking(rows), summary(rows), tuple(checks))


def settings_label(s: PlanSettings) -> str:
    c = s.scan_check
    return (f"{c.scans} single scans per formation, seed {c.seed}, Gauss-Newton tolerance "
            f"{c.tolerance:g}, prior sigma {s.prior.sigma_m:g} m")
