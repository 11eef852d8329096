"""A crossing flown by loops that each tick at their own times: separation keeping when
the companions run late.

A ring of ``m`` UAVs (one altitude) flies to the antipodal ring about a still target at its
centre, so every UAV crosses the middle at once: the densest crossing the separation zone
has to answer. Each UAV is its own loop, as a companion is: it ticks when its gap (drawn
by the caller's ``gaps``) has passed, computes ``control_step`` from the others' states as
they published them at their last tick, predicted linearly to now, with the zone widened
as the daemon widens it (:class:`companion.control.late.LateReaction`), and its vehicle
(:func:`sim_bridge.physics.lagged_velocity_step`) flies that setpoint until the next.
The batched simulator (:mod:`sim_bridge.simulator.swarm`) ticks every UAV at once; this
one is what a fleet host that cannot keep up looks like.

Pure: no clock; each UAV's gaps come from its own generator, so two runs that differ in
one setting draw the same gaps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.control import (
    ControlParams,
    ControlSettings,
    NeighbourKinematics,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    control_step,
)
from companion.control.late import LateReaction
from sim_bridge.physics import Limits, lagged_velocity_step

Gaps = Callable[[np.random.Generator], float]
"""One gap between two ticks of a loop, s, drawn from the loop's own generator."""

GAP_PROFILES: dict[str, Gaps] = {
    # a loop on time
    "ontime": lambda rng: 0.02 * rng.uniform(0.9, 1.1),
    # a host at 24 UAVs: 1-3 % of the intervals late (benchmarks/demo.py)
    "sporadic": lambda rng: (rng.uniform(0.03, 0.08) if rng.random() < 0.03
                             else 0.02 * rng.uniform(0.9, 1.1)),
    # a fleet host at 48 UAVs on two cores (docs/scale.md, "A pair closer than d_sep at 48")
    "stalls": lambda rng: 0.36 if rng.random() < 0.12 else rng.uniform(0.02, 0.06),
    # hosts that never keep up
    "late150": lambda rng: 0.15 * rng.uniform(0.5, 1.5),
    "late360": lambda rng: 0.36 * rng.uniform(0.5, 1.5),
}
"""The gap profiles of ``benchmarks/late_separation.py`` (and its CI subset), by name."""

ALTITUDE_M = 10.0
CONVERGED_M = 0.5
"""Every UAV this near its slot: the crossing is done (the demo's formation tolerance)."""


@dataclass(frozen=True, slots=True)
class Crossing:
    closest_m: float  # the closest approach of any pair
    close_pairs: int  # pairs that came closer than d_sep
    off_slot_m: float  # the farthest any UAV ended from its slot (the crossing was flown)
    converged_s: float | None  # when every UAV was first within CONVERGED_M of its slot


def fly_crossing(
    m: int,
    control: ControlSettings,
    gaps: Gaps,
    seed: int,
    *,
    tau_s: float = 0.3,
    duration_s: float = 25.0,
    physics_dt: float = 0.005,
    spacing_m: float = 1.2,
) -> Crossing:
    """Fly the crossing of ``m`` UAVs on a ring of radius ``spacing_m * m``; ``tau_s``: the
    vehicles' velocity lag; a tick falls on the first vehicle step at or after it."""
    if m < 2:
        raise ValueError(f"a crossing needs at least 2 UAVs, got {m}")
    params = ControlParams.from_settings(control)
    az = 2 * math.pi * np.arange(m) / m
    radius = spacing_m * m
    start = np.stack([radius * np.cos(az), radius * np.sin(az), np.full(m, ALTITUDE_M)], axis=1)
    offsets = tuple((-x, -y, ALTITUDE_M) for x, y, _ in start.tolist())  # the antipodal ring
    geometry = [
        SlotGeometry(i, i == 0, offsets, frozenset({(i - 1) % m, (i + 1) % m}))
        for i in range(m)
    ]
    target = TargetPrediction((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    limits = Limits(control.v_max_mps, control.a_max_mps2)
    rngs = [np.random.default_rng([seed, i]) for i in range(m)]
    reactions = [LateReaction(params) for _ in range(m)]
    p, v, cmd = start.copy(), np.zeros((m, 3)), np.zeros((m, 3))
    published = [(tuple(start[i].tolist()), (0.0, 0.0, 0.0), 0.0) for i in range(m)]
    next_tick = [float(rng.uniform(0.0, params.period)) for rng in rngs]
    last_tick: list[float | None] = [None] * m
    closest = math.inf
    close: set[tuple[int, int]] = set()
    rows, cols = np.triu_indices(m, 1)
    slots = np.array(offsets)
    converged: float | None = None
    for step in range(round(duration_s / physics_dt)):
        now = step * physics_dt
        for i in range(m):
            if now + 1e-9 < next_tick[i]:
                continue
            others = []
            for j in range(m):
                if j != i:
                    (px, py, pz), (vx, vy, vz), stamp = published[j]
                    age = now - stamp
                    others.append(NeighbourKinematics(
                        j, (px + vx * age, py + vy * age, pz + vz * age), (vx, vy, vz)))
            own = UavKinematics(tuple(p[i].tolist()), tuple(v[i].tolist()))
            sp = control_step(own, others, geometry[i], target, params.period,
                              reactions[i].at(now, last_tick[i]))
            cmd[i] = sp.velocity
            published[i] = (own.position, own.velocity, now)
            last_tick[i] = now
            next_tick[i] = now + gaps(rngs[i])
        p, v, _ = lagged_velocity_step(p, v, cmd, physics_dt, tau_s, limits)
        d = np.linalg.norm(p[rows] - p[cols], axis=1)
        closest = min(closest, float(d.min()))
        if converged is None and np.linalg.norm(p - slots, axis=1).max() <= CONVERGED_M:
            converged = now + physics_dt
        inside = d < control.d_sep_m
        close.update(zip(rows[inside].tolist(), cols[inside].tolist(), strict=True))
    off_slot = float(np.linalg.norm(p - slots, axis=1).max())
    return Crossing(closest, len(close), off_slot, converged)
