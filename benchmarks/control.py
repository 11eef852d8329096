"""Controller and simulator speed against the issue's targets (paper's figure in brackets).

    .venv/bin/python benchmarks/control.py [--repeat N]

- one per-UAV update (``control_step``, plain floats) with 5 neighbours, separation and
  limits on: median and p99 of single calls, target <= 20 us [paper: 1.11 ms per step, M=6];
- one batched step of the whole swarm, M = 6 and M = 100;
- a 60 s flight at 50 Hz (3000 steps) in the simulator: M = 6 (target <= 0.5 s wall) and
  M = 100 (target <= 2 s wall), median of ``--repeat`` runs after a warm-up.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from companion.control import (
    ControlParams,
    FormationArrays,
    NeighbourKinematics,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
    control_step_batched,
    preset,
)
from infoswarm.domain.plan import Plan, PlanFigures, Sensor, Slot
from sim_bridge.simulator import simulate


def ring_plan(m: int, radius: float = 40.0) -> Plan:
    """``m`` slots on two rings at +-20 deg elevation, each joined to its 2 nearest."""
    slots = []
    for k in range(m):
        az = 2 * math.pi * k / m
        el = math.radians(20.0 if k % 2 else -20.0)
        off = (
            radius * math.cos(el) * math.cos(az),
            radius * math.cos(el) * math.sin(az),
            radius * math.sin(el),
        )
        slots.append(Slot(index=k, sensor=Sensor.CAMERA, offset=off))
    edges = {(k, (k + 1) % m) for k in range(m)} | {(k, (k + 2) % m) for k in range(m)}
    edges = {(min(i, j), max(i, j)) for i, j in edges}
    zero = PlanFigures(
        logdet_f=0, objective_j=0, gamma=0, sinr_mean_db=0, sinr_min_db=0, sinr_floor_met=False
    )
    return Plan(
        plan_id=f"ring-{m}", created_unix=0, variant="benchmark", target=(0, 0, 0),
        slots=tuple(slots), edges=tuple(sorted(edges)), leader=0, figures=zero,
    )  # fmt: skip


def _floats(x: np.ndarray) -> tuple[float, float, float]:  # type: ignore[type-arg]
    return (float(x[0]), float(x[1]), float(x[2]))


def per_uav(plan: Plan, calls: int) -> tuple[float, float]:
    params = ControlParams.from_settings(preset("default"))
    geo = SlotGeometry.from_plan(plan, 1)
    rng = np.random.default_rng(0)
    p = plan.offsets() + rng.normal(scale=1.5, size=(plan.size, 3))
    v = rng.normal(scale=1.0, size=(plan.size, 3))
    # plain Python floats, as a companion has them (numpy scalars are slower to add)
    own = UavKinematics(_floats(p[1]), _floats(v[1]))
    others = [
        NeighbourKinematics(j, _floats(p[j]), _floats(v[j])) for j in range(plan.size) if j != 1
    ]
    target = TargetPrediction((0.0, 0.0, 0.0), (0.5, 0.3, 0.0))
    ns = time.perf_counter_ns
    samples = []
    for _ in range(calls):
        t0 = ns()
        control_step(own, others, geo, target, 0.02, params)
        samples.append(ns() - t0)
    return statistics.median(samples) / 1e3, float(np.percentile(samples, 99)) / 1e3


def batched(plan: Plan, calls: int) -> float:
    params = ControlParams.from_settings(preset("default"))
    f = FormationArrays.from_plan(plan)
    rng = np.random.default_rng(0)
    p = plan.offsets() + rng.normal(scale=1.5, size=(plan.size, 3))
    v = rng.normal(scale=1.0, size=(plan.size, 3))
    tp, tv = np.zeros(3), np.array([0.5, 0.3, 0.0])
    samples = []
    for _ in range(calls):
        t0 = time.perf_counter()
        control_step_batched(p, v, f, tp, tv, 0.02, params)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples) * 1e6


def flight(plan: Plan, repeat: int) -> float:
    settings = preset("default")
    simulate(plan, settings)  # warm-up
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(plan, settings)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from gcs.planning import PlanSettings, plan_formation

    alg2 = plan_formation(PlanSettings()).variants["alg2_sector"]
    big = ring_plan(100)
    med, p99 = per_uav(alg2, 20000)
    m6, m100 = flight(alg2, args.repeat), flight(big, max(1, args.repeat // 2))
    rows = [
        ("per-UAV update, 5 neighbours (median)", f"{med:.1f} us", "<= 20 us", "1.11 ms/step"),
        ("per-UAV update, 5 neighbours (p99)", f"{p99:.1f} us", "", ""),
        ("batched step, M = 6 (median)", f"{batched(alg2, 3000):.0f} us", "", ""),
        ("batched step, M = 100 (median)", f"{batched(big, 1000):.0f} us", "", ""),
        ("60 s at 50 Hz, M = 6 (median wall)", f"{m6:.3f} s", "<= 0.5 s", ""),
        ("60 s at 50 Hz, M = 100 (median wall)", f"{m100:.3f} s", "<= 2 s", ""),
    ]  # fmt: skip
    width = max(len(r[0]) for r in rows)
    print(f"{'figure':<{width}}  {'measured':>10}  {'target':>9}  paper")
    for name, value, target, paper in rows:
        print(f"{name:<{width}}  {value:>10}  {target:>9}  {paper}")


if __name__ == "__main__":
    main()
