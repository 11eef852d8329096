"""``plan_formation``: allocation, flip formations, baselines, each a ``domain.plan.Plan``.

Variants (keys of ``PlanningResult.variants``), all computed on every call:

- ``alg1``: the greedy allocation, as chosen (paper Alg. 1);
- ``alg2_sector``: the paper's sector heuristic on it (Alg. 2);
- ``alg2_exact``: the exact search over all 2^M flip patterns;
- ``ground``: Alg. 1 on the el >= 0 half of V, then the exact search with the ground flip
  (no UAV below the target);
- ``uniform``: the uniform enclosure baseline;
- ``refined``: the refinement beyond the paper (:mod:`gcs.planning.refine`), started from
  ``alg2_exact``, or from ``ground`` (with el >= 0 only) when ``settings.ground``.

``PlanningResult.plan`` is ``variants[settings.recommended]`` (default ``refined``); with
``settings.ground`` a recommended variant that puts a UAV below the target is replaced by
``ground``. The hemispherical baseline is a mean over random formations, so it is a row of
figures (``figures["hemispherical"]``), not a plan.

Leader rule: the slot of highest degree in the communication graph (it reaches the most
followers directly), ties to the slot nearest the formation's centroid, then the lowest
index.

The function is pure: same settings, same result (seeded generators; ``created_unix`` is an
argument, the plan id a hash of the settings and the variant).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from gcs.planning.allocation import Allocation, Limits, greedy
from gcs.planning.comms import adjacency, edges_of
from gcs.planning.coverage import sensor_fov
from gcs.planning.enclosure import hemispherical_draws, uniform_enclosure
from gcs.planning.figures import FormationFigures, formation_figures, mean_figures
from gcs.planning.formation import FlipResult, Problem, exact_search, sector_search
from gcs.planning.grid import CandidateSet, default_candidates
from gcs.planning.refine import refine, refine_pool
from gcs.planning.sensors import LIDAR, SENSOR_NAMES, Array, prior_information
from gcs.planning.settings import PlanSettings
from infoswarm.domain.plan import Plan, PlanFigures, Sensor, Slot
from infoswarm.errors import PlanningError

VARIANTS = ("alg1", "alg2_sector", "alg2_exact", "ground", "uniform", "refined")


@dataclass(frozen=True)
class Formation:
    """Offsets from the target and sensors of one formation, before it becomes a Plan."""

    r: Array
    sensor: npt.NDArray[np.int8]
    ground: bool = False


@dataclass(frozen=True)
class PlanningResult:
    settings: PlanSettings
    variants: dict[str, Plan]
    figures: dict[str, FormationFigures]
    """figures of every variant, and of "hemispherical" (mean of the random draws)"""
    plan: Plan
    allocation: Allocation
    """Alg. 1's choice on the air candidate set"""
    formations: dict[str, Formation]
    flips: dict[str, FlipResult]
    notes: tuple[str, ...] = field(default=())
    draws: tuple[Array, ...] = field(default=())
    """the hemispherical random formations (offsets, Alg. 1's sensors in order)"""


def limits_of(s: PlanSettings) -> Limits:
    a = s.allocation
    return Limits(a.n_max, a.d_sep_m, s.sensors.camera.fleet_max, s.sensors.lidar.fleet_max)


def allocate(c: CandidateSet, s: PlanSettings) -> Allocation:
    alloc = greedy(c, prior_information(s.prior.sigma_m), limits_of(s),
                   threshold=s.allocation.threshold)
    if len(alloc.chosen) < 2:
        raise PlanningError(
            f"Alg. 1 chose {len(alloc.chosen)} UAV(s); a formation needs at least 2: lower "
            "allocation.threshold or the costs, or raise the fleet caps")
    return alloc


def flip_problem(f: Formation, s: PlanSettings) -> Problem:
    hfov, reach = sensor_fov(f.sensor, s)
    return Problem(f.r, hfov, reach, s.coverage, s.comms, s.allocation.d_sep_m, f.ground)


def choose_leader(r: Array, adj: npt.NDArray[np.bool_]) -> int:
    degree = adj.sum(axis=1)
    gap = np.linalg.norm(r - r.mean(axis=0), axis=1)
    order = np.lexsort((np.arange(r.shape[0]), gap, -degree))
    return int(order[0])


def to_plan(name: str, f: Formation, figs: FormationFigures, s: PlanSettings,
            created_unix: float) -> Plan:
    adj = adjacency(f.r[None])[0]
    digest = hashlib.sha256((s.model_dump_json() + name).encode()).hexdigest()[:12]
    slots = tuple(
        Slot(index=i, sensor=Sensor(SENSOR_NAMES[int(f.sensor[i])]),
             offset=(float(f.r[i, 0]), float(f.r[i, 1]), float(f.r[i, 2])))
        for i in range(f.r.shape[0]))
    return Plan(
        plan_id=f"{name}-{digest}", created_unix=created_unix, variant=name, ground=f.ground,
        target=s.target_enu_m, slots=slots, edges=edges_of(adj),
        leader=choose_leader(f.r, adj),
        figures=PlanFigures(logdet_f=figs.logdet_f, objective_j=figs.objective_j,
                            gamma=figs.gamma, sinr_mean_db=_finite_or_none(figs.sinr_mean_db),
                            sinr_min_db=_finite_or_none(figs.sinr_min_db),
                            sinr_floor_met=figs.floor_met))


def _finite_or_none(x: float) -> float | None:
    """SINR of a formation without links is +inf: the plan says None (no link)."""
    return x if math.isfinite(x) else None


def _chosen(c: CandidateSet, alloc: Allocation, ground: bool = False) -> Formation:
    idx = np.array(alloc.chosen)
    return Formation(c.r[idx], c.sensor[idx], ground)


def _flip_notes(name: str, res: FlipResult, s: PlanSettings) -> list[str]:
    flipped = [i for i, b in enumerate(res.pattern) if b]
    out = [f"{name}: flipped slots {flipped} ({res.evaluated} patterns checked)"]
    if not res.separated:
        out.append(f"{name}: no flip pattern keeps d_sep = {s.allocation.d_sep_m} m")
    if not res.floor_met:
        out.append(f"{name}: no flip pattern meets the SINR floor ({s.comms.sinr_min_db} dB);"
                   " fell back to the largest minimum SINR")
    return out


def _all_figures(formations: dict[str, Formation], draws: list[Array],
                 sensor: npt.NDArray[np.int8], s: PlanSettings) -> dict[str, FormationFigures]:
    """Figures of every formation and the hemispherical mean; one fading stream per row."""
    def rng(name: str) -> np.random.Generator:
        return np.random.default_rng([s.comms.seed, *name.encode()])

    out = {name: formation_figures(f.r, f.sensor, s, rng(name))
           for name, f in formations.items()}
    if draws:
        out["hemispherical"] = mean_figures(
            [formation_figures(r, sensor, s, rng(f"hemispherical{i}"))
             for i, r in enumerate(draws)])
    return out


def plan_formation(settings: PlanSettings, created_unix: float = 0.0) -> PlanningResult:
    """Plan every variant; see the module docstring."""
    s, fm = settings, settings.formation
    air_v, ground_v = default_candidates(s), default_candidates(s, above_only=True)
    alloc, g_alloc = allocate(air_v, s), allocate(ground_v, s)
    alg1, ground_start = _chosen(air_v, alloc), _chosen(ground_v, g_alloc, ground=True)

    notes: list[str] = []

    def best_flips(f: Formation, name: str) -> FlipResult:
        """The exact search over 2^M patterns, or the sector heuristic past its cap."""
        m = f.r.shape[0]
        if m <= fm.exact_max_uavs:
            return exact_search(flip_problem(f, s), fm.exact_max_uavs)
        notes.append(f"{name}: {m} UAVs is past the exact search's cap "
                     f"(formation.exact_max_uavs = {fm.exact_max_uavs}): the sector "
                     "heuristic stands in")
        return sector_search(flip_problem(f, s), fm.sectors)

    flips = {
        "alg2_sector": sector_search(flip_problem(alg1, s), fm.sectors),
        "alg2_exact": best_flips(alg1, "alg2_exact"),
        "ground": best_flips(ground_start, "ground"),
    }
    notes += [n for name, res in flips.items() for n in _flip_notes(name, res, s)]
    formations = {"alg1": alg1}
    for name, res in flips.items():
        start = ground_start if name == "ground" else alg1
        formations[name] = Formation(res.r, start.sensor, start.ground)
    formations["uniform"] = Formation(uniform_enclosure(alg1.r), alg1.sensor)
    base = formations["ground"] if s.ground else formations["alg2_exact"]
    refined = refine(base.r, base.sensor, refine_pool(s, above_only=s.ground), s,
                     target_logdet=g_alloc.logdet_f if s.ground else alloc.logdet_f,
                     uniform=formations["uniform"].r)
    formations["refined"] = Formation(refined.r, base.sensor, ground=s.ground)
    notes.append(f"refined: {refined.start} ({refined.moves} move(s))")

    draws = hemispherical_draws(ground_v, alg1.sensor, s.allocation.d_sep_m,
                                fm.hemispherical_draws, np.random.default_rng(fm.seed))
    figures = _all_figures(formations, draws, alg1.sensor, s)
    notes.append(f"ground: log det F {g_alloc.logdet_f:.4f} for Alg. 1 on el >= 0, "
                 f"{figures['ground'].logdet_f:.4f} after the ground flips")
    if len(draws) < fm.hemispherical_draws:
        notes.append(f"hemispherical: only {len(draws)} of {fm.hemispherical_draws} random "
                     "formations fit the grid with d_sep")
    n_lidar = int(np.sum(alg1.sensor == LIDAR))
    notes.append(
        f"Alg. 1 chose {n_lidar} LiDAR + {alg1.r.shape[0] - n_lidar} cameras; the paper "
        "reports 2 LiDAR + 4 cameras, which does not follow from its printed covariances "
        "(spec, UAV-sensor allocation)")
    variants = {name: to_plan(name, formations[name], figures[name], s, created_unix)
                for name in VARIANTS}
    chosen = s.recommended
    if s.ground and np.any(formations[chosen].r[:, 2] < -1e-9):
        notes.append(f"recommended '{chosen}' puts a UAV below a ground target: 'ground' used")
        chosen = "ground"
    return PlanningResult(settings=s, variants=variants, figures=figures,
                          plan=variants[chosen], allocation=alloc, formations=formations,
                          flips=flips, notes=tuple(notes), draws=tuple(draws))


def draw_plan(result: PlanningResult, k: int, created_unix: float = 0.0) -> Plan:
    """The ``k``-th hemispherical random formation as a plan to fly (the flown comparison of
    the paper's task-level claim: the same sensors, placed at random on the upper half of V)."""
    if not 0 <= k < len(result.draws):
        raise PlanningError(f"hemispherical draw {k} does not exist: the planner drew "
                            f"{len(result.draws)} (0..{len(result.draws) - 1})")
    s = result.settings
    f = Formation(result.draws[k], result.formations["alg1"].sensor)
    name = f"hemispherical{k}"
    figs = formation_figures(f.r, f.sensor, s, np.random.default_rng([s.comms.seed,
                                                                      *name.encode()]))
    return to_plan(name, f, figs, s, created_unix)
