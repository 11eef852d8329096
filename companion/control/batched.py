"""The law of :mod:`companion.control.law` for every UAV at once, on arrays.

The simulator's path. Same equations, same order of limits; a test holds it to the per-UAV
function to 1e-12. States must be finite here (the simulator's are by construction); the
guards for bad inputs live in the per-UAV function that flies on an aircraft.

Pair terms run over lists of directed pairs, summed back per UAV with ``bincount``: the
graph's edges for the formation term (``e_ij = q_i - q_j`` with ``q = p - o``), and for the
separation keeping only the pairs that can be inside a zone this step (a cheap ``(M, M)``
distance screen with the largest zone the current speeds allow). That keeps a step linear
in the number of UAVs near each other, not quadratic in M times 3.

Every state here counts as fresh (the simulator's are), so a follower tracks its own slot
(``orphan_tracks_slot``) only when the graph gives it no neighbour at all; the per-UAV
function also does so when its neighbours' states are stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.control.law import (
    APF_MIN_RANGE_M,
    COINCIDENT_M,
    fallback_direction,
    setpoint_horizon,
)
from companion.control.settings import Law
from companion.control.types import ControlParams
from infoswarm.domain.plan import Plan

Array = npt.NDArray[np.float64]
Index = npt.NDArray[np.intp]


@dataclass(frozen=True)
class FormationArrays:
    """The plan as arrays: offsets ``(M, 3)``, directed edges, leader, fallback directions."""

    offsets: Array
    src: Index  # (2E,) directed edges src -> dst, both directions of every graph edge
    dst: Index
    leader: int
    fallback: Array  # (M, M, 3): push direction of i from j when they coincide
    orphans: Array  # (M,) 1.0 for the leader and each slot with no graph neighbour, else 0
    leader_only: Array  # (M,) 1.0 for the leader, else 0
    edge_sum: Array  # (M, 2E) incidence: edge_sum @ x sums x over each UAV's edges
    pair_i: Index | None  # every ordered pair (i, j), i != j, for small swarms (else None)
    pair_j: Index | None
    pair_sum: Array | None  # (M, M (M - 1)) incidence of those pairs

    @property
    def size(self) -> int:
        return int(self.offsets.shape[0])

    @classmethod
    def from_plan(cls, plan: Plan) -> FormationArrays:
        m = plan.size
        pairs = [(i, j) for i, j in plan.edges] + [(j, i) for i, j in plan.edges]
        pairs.sort()
        src = np.array([i for i, _ in pairs], dtype=np.intp)
        dst = np.array([j for _, j in pairs], dtype=np.intp)
        offs = [s.offset for s in plan.slots]
        fb = np.array([[fallback_direction(offs, i, j) for j in range(m)] for i in range(m)])
        leader_only = np.zeros(m)
        leader_only[plan.leader] = 1.0
        orphans = np.maximum(leader_only, np.bincount(src, minlength=m) == 0)
        pair_i = pair_j = pair_sum = None
        if m <= SMALL_SWARM:
            ii, jj = np.nonzero(~np.eye(m, dtype=bool))
            pair_i, pair_j = ii.astype(np.intp), jj.astype(np.intp)
            pair_sum = _incidence(pair_i, m)
        return cls(
            offsets=plan.offsets(),
            src=src,
            dst=dst,
            leader=plan.leader,
            fallback=fb.reshape(m, m, 3),
            orphans=orphans,
            leader_only=leader_only,
            edge_sum=_incidence(src, m),
            pair_i=pair_i,
            pair_j=pair_j,
            pair_sum=pair_sum,
        )


SMALL_SWARM = 24
"""Up to this many UAVs, the separation checks every pair (no distance screen)."""


def _incidence(rows: Index, m: int) -> Array:
    out = np.zeros((m, rows.size))
    out[rows, np.arange(rows.size)] = 1.0
    return out


@dataclass(frozen=True)
class BatchedSetpoints:
    velocity: Array  # (M, 3) m/s
    yaw: Array  # (M,) rad
    accel: Array  # (M, 3) m/s^2, commanded u / m after the limits


def _norms(x: Array) -> Array:
    n: Array = np.sqrt(np.einsum("ij,ij->i", x, x))
    return n


def _clip_rows(x: Array, limit: Array | float) -> tuple[Array, Array]:
    """Rows of ``x`` scaled to at most ``limit``; also their norms (none for no limit)."""
    if isinstance(limit, float) and limit == math.inf:
        return x, _EMPTY
    n = np.sqrt(np.einsum("ij,ij->i", x, x))
    if not np.count_nonzero(n > limit):
        return x, n
    scale = limit / np.maximum(np.maximum(n, limit), 1e-300)
    return x * scale[:, None], np.minimum(n, limit)


_EMPTY = np.empty(0)


def _sum_rows(rows: Index, values: Array, m: int) -> Array:
    """``out[i] = sum of values[k] over k with rows[k] == i``; ``values`` is ``(K, 3)``."""
    out = np.empty((m, 3))
    for c in range(3):
        out[:, c] = np.bincount(rows, weights=values[:, c], minlength=m)
    return out


def _directions(
    p: Array, i: Index, j: Index, fallback: Array
) -> tuple[Array, Array, npt.NDArray[np.bool_]]:
    """Unit vectors from ``p[j]`` to ``p[i]``, distances, and which pairs coincide."""
    rvec = p[i] - p[j]
    r = _norms(rvec)
    coincident = r < COINCIDENT_M
    if not np.count_nonzero(coincident):
        return rvec / r[:, None], r, coincident
    n = rvec / np.maximum(r, COINCIDENT_M)[:, None]
    n[coincident] = fallback[i[coincident], j[coincident]]
    return n, r, coincident


def _apf_repulsion(p: Array, f: FormationArrays, params: ControlParams) -> Array:
    m = p.shape[0]
    src, dst = f.src, f.dst
    rvec = p[src] - p[dst]
    r = _norms(rvec)
    act = r < params.apf_d0
    if not np.count_nonzero(act):
        return np.zeros((m, 3))
    src, dst, rvec, r = src[act], dst[act], rvec[act], r[act]
    coincident = r < COINCIDENT_M
    re = np.where(coincident, APF_MIN_RANGE_M, np.maximum(r, APF_MIN_RANGE_M))
    rr = np.where(coincident, 1.0, r)
    if np.count_nonzero(coincident):
        rvec[coincident] = f.fallback[src[coincident], dst[coincident]]
    g = params.apf_kr * (1.0 / re - 1.0 / params.apf_d0) / (re * re * rr)
    return _sum_rows(src, g[:, None] * rvec, m)


def _separation(
    p: Array, v: Array, a: Array, f: FormationArrays, params: ControlParams
) -> Array | None:
    """The separation push of every UAV, before the priority clip (see ``law``); None when
    no UAV is in another's zone."""
    m = p.shape[0]
    if m < 2:
        return None
    if f.pair_i is not None and f.pair_j is not None and f.pair_sum is not None:
        pushes = _pair_pushes(p, v, a, f.pair_i, f.pair_j, f, params)
        return None if pushes is None else f.pair_sum @ pushes
    vrel = 2.0 * float(_norms(v).max())
    reach = params.zone_base + vrel * params.reaction_s + vrel * vrel / (2.0 * params.a_brake)
    sq = np.einsum("ij,ij->i", p, p)
    d2 = sq[:, None] + sq[None, :] - 2.0 * (p @ p.T)  # screen only: exact values below
    np.fill_diagonal(d2, np.inf)
    i, j = np.nonzero(d2 < (reach + 1.0) ** 2)
    if i.size == 0:
        return None
    pushes = _pair_pushes(p, v, a, i, j, f, params)
    return None if pushes is None else _sum_rows(i, pushes, m)


def _pair_pushes(
    p: Array, v: Array, a: Array, i: Index, j: Index, f: FormationArrays, params: ControlParams
) -> Array | None:
    """The push on ``i`` from ``j`` for each listed pair, ``(K, 3)``, zero outside the
    zones; None when no pair is inside one."""
    n, r, _ = _directions(p, i, j, f.fallback)
    vc = np.maximum(np.einsum("ij,ij->i", v[j] - v[i], n), 0.0)
    zone = params.zone_base + vc * params.reaction_s + vc * vc / (2.0 * params.a_brake)
    inside = r < zone
    if not np.count_nonzero(inside):
        return None
    toward = np.einsum("ij,ij->i", a[i], n)
    push = (params.sep_gain * (zone - r) + np.maximum(-toward, 0.0)) * inside
    return _push_vectors(push, n, params)


def _push_vectors(push: Array, n: Array, params: ControlParams) -> Array:
    """Each pair's push: ``push`` along ``n`` plus the sidestep along ``z x n``."""
    s = push[:, None] * n
    if params.sidestep > 0.0:
        side = params.sidestep * push
        s[:, 0] -= side * n[:, 1]
        s[:, 1] += side * n[:, 0]
    return s


def _handover(d: Array, params: ControlParams) -> Array:
    """The assembly's weight at each distance from the slot (the smoothstep of ``law``)."""
    x = np.clip((d - params.asm_inner) / params.asm_band, 0.0, 1.0)
    out: Array = x * x * (3.0 - 2.0 * x)
    return out


def _assembly(a: Array, s: Array, v: Array, target_v: Array, params: ControlParams) -> Array:
    """The law's acceleration blended toward the straight approach to the slot (``s`` is
    each UAV's offset from its slot), as in ``law``."""
    d = _norms(s)
    b = _handover(d, params)
    if not np.count_nonzero(b):
        return a
    c = np.minimum(params.asm_speed, params.asm_k_approach * d) / np.maximum(d, 1e-300)
    a_asm = params.asm_k_velocity * (target_v - c[:, None] * s - v)
    out: Array = a + b[:, None] * (a_asm - a)
    return out


def control_step_batched(
    p: Array,
    v: Array,
    formation: FormationArrays,
    target_p: Array,
    target_v: Array,
    dt: float,
    params: ControlParams,
    yaw: Array | None = None,
) -> BatchedSetpoints:
    """Every UAV's setpoint at once; ``p``, ``v`` are ``(M, 3)``, the target ``(3,)``.

    ``yaw`` is kept where the target is straight overhead, as in ``control_step``.
    """
    m = p.shape[0]
    dt = min(max(dt, 0.0), params.dt_max)
    q = p - formation.offsets
    w = v - target_v if params.damp_target else v

    if params.law is Law.APF:
        u = -params.apf_ka * (q - target_p) + _apf_repulsion(p, formation, params)
        u -= params.k2 * w
    else:
        src, dst = formation.src, formation.dst
        e = q[src] - q[dst]
        if params.law is Law.LOG:
            e = e / (1.0 + np.einsum("ij,ij->i", e, e) * params.inv_l2)[:, None]
        u = -params.k1 * (formation.edge_sum @ e) - params.k2 * w
        tracks = formation.orphans if params.orphan_tracks_slot else formation.leader_only
        u -= (params.kp * tracks)[:, None] * (q - target_p)
    a = u * params.inv_mass
    if params.assembly:
        a = _assembly(a, q - target_p, v, target_v, params)
    a, _ = _clip_rows(a, params.a_max)

    s = _separation(p, v, a, formation, params) if params.separation else None
    if s is not None:
        if math.isfinite(params.a_max):
            s, sn = _clip_rows(s, params.a_max)
            a, _ = _clip_rows(a, params.a_max - sn)
        a = a + s

    v_sp, _ = _clip_rows(v + a * setpoint_horizon(dt, params.lag), params.v_max)
    rx = p[:, 0] - target_p[0]
    ry = p[:, 1] - target_p[1]
    yaw_out = np.arctan2(-ry, -rx)
    overhead = np.hypot(rx, ry) <= 1e-6
    if np.count_nonzero(overhead):
        keep = np.zeros(m) if yaw is None else yaw
        yaw_out = np.where(overhead, keep, yaw_out)
    return BatchedSetpoints(v_sp, yaw_out, a)
