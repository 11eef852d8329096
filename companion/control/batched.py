"""The law of :mod:`companion.control.law` for every UAV at once, on arrays.

The simulator's path. Same equations, same order of limits; a test holds it to the per-UAV
function to 1e-12. States must be finite here (the simulator's are by construction); the
guards for bad inputs live in the per-UAV function that flies on an aircraft.

Pair terms use dense ``(M, M)`` matrices: with ``q = p - o`` the formation error is
``e_ij = q_i - q_j``, so one broadcast gives every pair. For the sizes flown here
(M <= a few hundred) this is faster than edge lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.control.law import APF_MIN_RANGE_M, COINCIDENT_M, fallback_direction
from companion.control.settings import Law
from companion.control.types import ControlParams
from protocol.plan import Plan

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class FormationArrays:
    """The plan as arrays: offsets ``(M, 3)``, adjacency ``(M, M)``, leader, fallbacks."""

    offsets: Array
    adjacency: npt.NDArray[np.bool_]
    leader: int
    fallback: Array  # (M, M, 3): push direction of i from j when they coincide

    @property
    def size(self) -> int:
        return int(self.offsets.shape[0])

    @classmethod
    def from_plan(cls, plan: Plan) -> FormationArrays:
        m = plan.size
        adj = np.zeros((m, m), dtype=bool)
        for i, j in plan.edges:
            adj[i, j] = adj[j, i] = True
        offs = [s.offset for s in plan.slots]
        fb = np.array([[fallback_direction(offs, i, j) for j in range(m)] for i in range(m)])
        return cls(plan.offsets(), adj, plan.leader, fb.reshape(m, m, 3))


@dataclass(frozen=True)
class BatchedSetpoints:
    velocity: Array  # (M, 3) m/s
    yaw: Array  # (M,) rad
    accel: Array  # (M, 3) m/s^2, commanded u / m after the limits


def _clip_rows(x: Array, limit: Array | float) -> tuple[Array, Array]:
    """Rows of ``x`` scaled to at most ``limit``; also the norms after scaling."""
    n = np.sqrt(np.einsum("ij,ij->i", x, x))
    over = n > limit
    if not over.any():
        return x, n
    scale = np.where(over, limit / np.where(over, n, 1.0), 1.0)
    return x * scale[:, None], np.where(over, limit, n)


def control_step_batched(
    p: Array,
    v: Array,
    formation: FormationArrays,
    target_p: Array,
    target_v: Array,
    dt: float,
    params: ControlParams,
    yaw: Array | None = None,
    reference: Array | None = None,
) -> BatchedSetpoints:
    """Every UAV's setpoint at once; ``p``, ``v`` are ``(M, 3)``, the target ``(3,)``.

    ``yaw`` (kept when the target is overhead) and ``reference`` (the velocity the setpoint
    integrates from, held within ``reference_tolerance`` of ``v``) as in ``control_step``.
    """
    m = p.shape[0]
    dt = min(max(dt, 0.0), params.dt_max)
    q = p - formation.offsets
    w = v - target_v if params.damp_target else v
    adj = formation.adjacency
    need_r = params.separation or params.law is Law.APF
    if need_r:
        rvec = p[:, None, :] - p[None, :, :]  # (M, M, 3): p_i - p_j
        r = np.sqrt(np.einsum("ijk,ijk->ij", rvec, rvec))
        coincident = r < COINCIDENT_M
        np.fill_diagonal(coincident, False)
        r_safe = np.where(r > 0.0, r, 1.0)  # the diagonal (and exact coincidence) only

    if params.law is Law.APF:
        act = adj & (r < params.apf_d0)
        if act.any():
            re = np.where(coincident, APF_MIN_RANGE_M, np.maximum(r, APF_MIN_RANGE_M))
            rr = np.where(coincident, 1.0, r_safe)
            mag = params.apf_kr * (1.0 / re - 1.0 / params.apf_d0) / (re * re * rr)
            g = np.where(act, mag, 0.0)
            dirs = np.where(coincident[:, :, None], formation.fallback, rvec)
            f = np.einsum("ij,ijk->ik", g, dirs)
        else:
            f = np.zeros((m, 3))
        u = -params.apf_ka * (q - target_p) + f - params.k2 * w
    else:
        e = q[:, None, :] - q[None, :, :]
        if params.law is Law.LOG:
            g = adj / (1.0 + np.einsum("ijk,ijk->ij", e, e) * params.inv_l2)
        else:
            g = adj.astype(np.float64)
        u = -params.k1 * np.einsum("ij,ijk->ik", g, e) - params.k2 * w
        tracks = np.zeros(m, dtype=bool)
        tracks[formation.leader] = True
        if params.orphan_tracks_slot:
            tracks |= ~adj.any(axis=1)
        u[tracks] -= params.kp * (q[tracks] - target_p)
    a, _ = _clip_rows(u * params.inv_mass, params.a_max)

    if params.separation:
        n = np.where(coincident[:, :, None], formation.fallback, rvec / r_safe[:, :, None])
        dv = v[None, :, :] - v[:, None, :]  # v_j - v_i
        vc = np.maximum(np.einsum("ijk,ijk->ij", dv, n), 0.0)
        zone = params.d_sep + vc * params.reaction_s + vc * vc / (2.0 * params.a_brake)
        inside = r < zone
        np.fill_diagonal(inside, False)
        if inside.any():
            toward = np.einsum("ik,ijk->ij", a, n)
            push = params.sep_gain * (zone - r) + np.maximum(-toward, 0.0)
            push = np.where(inside, push, 0.0)
            s = np.einsum("ij,ijk->ik", push, n)
            if params.sidestep > 0.0:
                side = params.sidestep * push
                s[:, 0] -= np.einsum("ij,ij->i", side, n[:, :, 1])
                s[:, 1] += np.einsum("ij,ij->i", side, n[:, :, 0])
            if math.isfinite(params.a_max):
                s, sn = _clip_rows(s, params.a_max)
                a, _ = _clip_rows(a, params.a_max - sn)
            a = a + s
    base = v
    if reference is not None:
        lead, _ = _clip_rows(reference - v, params.ref_tol)
        base = v + lead
    v_sp, _ = _clip_rows(base + a * dt, params.v_max)
    rx = p[:, 0] - target_p[0]
    ry = p[:, 1] - target_p[1]
    yaw_out = np.arctan2(-ry, -rx)
    overhead = rx * rx + ry * ry <= 1e-12
    if overhead.any():
        keep = np.zeros(m) if yaw is None else yaw
        yaw_out = np.where(overhead, keep, yaw_out)
    return BatchedSetpoints(v_sp, yaw_out, a)
