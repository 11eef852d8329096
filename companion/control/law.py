"""One UAV's control update, in plain floats (a companion runs this at 50 Hz).

The law, for UAV ``i`` with fresh formation neighbours ``M_i`` (spec "Flight control")::

    q_i  = p_i - o_i                      (position minus the slot's offset from the target)
    e_ij = q_i - q_j                      (= p_i - p_j - d_ij, d_ij = o_i - o_j)
    w_i  = v_i - v_ref                    (v_ref = v_t with damping "target", else 0)
    log:       u_i = -k1 sum_j e_ij / (1 + |e_ij|^2 / l^2) - k2 w_i [- kp (q_i - p_t)]
    quadratic: u_i = -k1 sum_j e_ij                        - k2 w_i [- kp (q_i - p_t)]
    apf:       u_i = -ka (q_i - p_t) + sum_j kr (1/r - 1/d0) r_ij / r^3 [r < d0] - k2 w_i

The bracketed term is the leader's (and, with ``orphan_tracks_slot``, that of a follower
with no fresh neighbour). Then, in this order: ``a = u / m``; the assembly blend (below);
the separation push (below)
with priority over the law within ``a_max``; the velocity setpoint one period ahead,
``v + a h`` clamped to ``v_max`` (``h = dt`` for the double integrator, see
:func:`setpoint_horizon`); the yaw that faces the target.

Assembly: with ``s_i = q_i - p_t`` (the UAV's offset from its slot about the predicted
target) at distance ``d = |s_i|``, the straight approach is ``a_asm = kv (v_t - s_i
min(v_asm, ka d) / d - v_i)``, and the law's ``a`` becomes ``a + beta(d) (a_asm - a)`` with
``beta`` the smoothstep from 0 at ``assembly_inner_m`` to 1 at ``assembly_outer_m``: C1 in
the state, so the commanded velocity has no step; inside the inner radius the formation
law is untouched (and its Lyapunov function holds).

Separation keeping: for every other UAV at distance ``r`` closing at ``v_c`` (m/s), the
zone is ``d_sep + buffer + v_c t_react + v_c^2 / (2 a_max)`` (reaction plus braking
distance), plus the other's ``clearance`` (0 but for a silent UAV, whose place is known only
within it: :mod:`companion.control.silent`); inside it the UAV is pushed away (see
:func:`_separation_push`).

:func:`companion.control.batched.control_step_batched` is the same law on arrays for every
UAV at once (the simulator's path); a test holds the two to 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from companion.control.settings import Law
from companion.control.types import (
    ControlParams,
    HeardState,
    NeighbourKinematics,
    Setpoint,
    SetpointStatus,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
    Vec3,
)

COINCIDENT_M = 1e-6
"""Below this distance two UAVs are coincident: the push takes the fallback direction."""

APF_MIN_RANGE_M = 1e-3
"""The APF's 1/r^3 is evaluated at no less than this range (keeps it finite)."""

_ZERO: Vec3 = (0.0, 0.0, 0.0)


def _finite(v: Vec3) -> bool:
    # one call: NaN and infinities propagate through the sum (a sum that overflows,
    # ~1e308, is refused too, which is what such a value deserves)
    return math.isfinite(v[0] + v[1] + v[2])


def fallback_direction(offsets: Sequence[Vec3], i: int, j: int) -> Vec3:
    """Unit vector pushing ``i`` away from ``j`` when they coincide.

    The planned direction ``o_i - o_j`` when the slots differ, else +x for the lower slot
    and -x for the higher one: antisymmetric, so the two UAVs split apart.
    """
    m = len(offsets)
    if 0 <= i < m and 0 <= j < m:
        oi, oj = offsets[i], offsets[j]
        dx, dy, dz = oi[0] - oj[0], oi[1] - oj[1], oi[2] - oj[2]
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if n > COINCIDENT_M:
            return (dx / n, dy / n, dz / n)
    return (1.0, 0.0, 0.0) if i < j else (-1.0, 0.0, 0.0)


def face_target_yaw(rx: float, ry: float, fallback: float) -> float:
    """``atan2(-r_y, -r_x)`` for ``r = p - p_t``; ``fallback`` when the target is overhead."""
    if rx * rx + ry * ry <= 1e-12:
        return fallback if math.isfinite(fallback) else 0.0
    return math.atan2(-ry, -rx)


def setpoint_horizon(dt: float, lag: float) -> float:
    """How far ahead the velocity setpoint integrates the acceleration, s.

    ``dt`` for the double integrator (``lag = 0``). For a vehicle whose velocity follows
    its setpoint with time constant ``lag`` (exactly, over a step: ``v' = v + (v_sp - v)
    (1 - exp(-dt / lag))``), ``dt / (1 - exp(-dt / lag))``: the setpoint that makes the
    velocity change by ``a dt`` in one step, i.e. the lag inverted.
    """
    if lag <= 0.0 or dt <= 0.0:
        return dt
    return dt / -math.expm1(-dt / lag)


def _handover(d: float, params: ControlParams) -> float:
    """The assembly's weight at distance ``d`` from the slot: 0 inside the inner radius, 1
    beyond the outer, the smoothstep ``x^2 (3 - 2 x)`` across the band (C1)."""
    x = (d - params.asm_inner) / params.asm_band
    if x <= 0.0:
        return 0.0
    return 1.0 if x >= 1.0 else x * x * (3.0 - 2.0 * x)


def _hold(own: UavKinematics) -> Setpoint:
    return Setpoint(
        velocity=_ZERO,
        yaw=own.yaw if math.isfinite(own.yaw) else 0.0,
        accel=_ZERO,
        status=SetpointStatus.HOLD,
    )


def _separation_push(
    a_nom: Vec3, inside: list[tuple[float, float, float, float]], params: ControlParams
) -> Vec3:
    """The push away from every UAV whose zone this one is in, m/s^2.

    ``inside`` holds, per such UAV ``j``, the unit vector ``n`` from ``j`` to this UAV and
    the zone's depth. The push is ``gain * depth`` along ``n``, plus whatever part of the
    law's acceleration ``a_nom`` points at ``j`` (so the law cannot press two UAVs
    together), plus ``sidestep`` times that along ``z x n`` (both turn the same way).
    """
    sx = sy = sz = 0.0
    for nx, ny, nz, depth in inside:
        toward = a_nom[0] * nx + a_nom[1] * ny + a_nom[2] * nz
        push = params.sep_gain * depth + max(-toward, 0.0)
        side = params.sidestep * push
        sx += push * nx - side * ny
        sy += push * ny + side * nx
        sz += push * nz
    return (sx, sy, sz)


class OthersScreen:
    """Which other UAVs can change this UAV's :func:`control_step` at all, decided before
    their kinematics are built (a companion hears every UAV of the swarm, and most of a
    large swarm is far away: issue 11).

    Kept: every graph neighbour of the slot (the formation sum), every UAV with a
    non-finite state (the law drops and counts it), and every UAV whose distance is less
    than the largest separation zone it could open at their relative speed ``w``:
    ``d_sep + buffer + w t_react + w^2 / (2 a_max)``. The law's zone takes the closing
    speed, the part of the relative velocity along the line between them, which is at most
    ``w``: a UAV left out is outside its zone, and the step is the same without it (a test
    holds the two equal). Without separation keeping, only the formation's own are kept.
    Our own slot is left out too (the law skips it).
    """

    __slots__ = ("_base", "_formation", "_p", "_react", "_separation", "_slot", "_two_a",
                 "_v")

    MARGIN = 1e-9
    """Relative and absolute (m) slack on the bound, far beyond rounding: a UAV at its
    zone's edge is kept."""

    def __init__(self, own: UavKinematics, geometry: SlotGeometry,
                 params: ControlParams) -> None:
        self._slot = geometry.slot
        # an index there outside the plan's slots (a plan has none) keeps a UAV the law then
        # only separates from: kept needlessly, still exact
        self._formation = geometry.neighbours
        self._p, self._v = own.position, own.velocity
        self._separation = params.separation
        self._base, self._react = params.zone_base, params.reaction_s
        self._two_a = 2.0 * params.a_brake

    def keeps_still(self, position: Vec3, clearance: float) -> bool:
        """Whether a still obstacle at ``position`` whose zone is widened by ``clearance``
        (a silent UAV, :mod:`companion.control.silent`) can change the step: nearer than
        its zone's reach at this UAV's own speed, which bounds the closing speed on a still
        one. Never in the formation (its index is past the plan's slots), so without
        separation keeping, never."""
        if not self._separation:
            return False
        vx, vy, vz = self._v
        w2 = vx * vx + vy * vy + vz * vz
        reach = self._base + clearance + math.sqrt(w2) * self._react + w2 / self._two_a
        reach += self.MARGIN * reach + self.MARGIN
        rx, ry, rz = self._p[0] - position[0], self._p[1] - position[1], self._p[2] - position[2]
        return not rx * rx + ry * ry + rz * rz >= reach * reach  # NaN: kept

    def select(self, heard: Mapping[int, HeardState], slots: Mapping[int, int], beyond: int,
               now: float) -> list[NeighbourKinematics]:
        """The UAVs of ``heard`` (by id) that can change the step, each predicted to ``now``
        at its velocity (``p + v max(0, now - stamp)``), in the order of ``heard``. One in
        ``slots`` (id -> slot index) has its slot; another the index ``beyond + id``, past
        the plan's slots (kept clear of, never flown with). One pass, in plain floats: at
        48 UAVs this runs on 47 states every tick."""
        own_slot, formation, separation = self._slot, self._formation, self._separation
        px, py, pz = self._p
        vx, vy, vz = self._v
        base, react, two_a, margin = self._base, self._react, self._two_a, self.MARGIN
        isfinite, sqrt = math.isfinite, math.sqrt
        out: list[NeighbourKinematics] = []
        for uav_id, state in heard.items():
            slot = slots.get(uav_id)
            index = beyond + uav_id if slot is None else slot
            if index == own_slot:
                continue
            (x, y, z), velocity = state.position, state.velocity
            ux, uy, uz = velocity
            dt = max(0.0, now - state.stamp)
            x, y, z = x + ux * dt, y + uy * dt, z + uz * dt
            if index not in formation and isfinite(x + y + z + ux + uy + uz):
                if not separation:
                    continue
                rx, ry, rz = px - x, py - y, pz - z
                wx, wy, wz = ux - vx, uy - vy, uz - vz
                w2 = wx * wx + wy * wy + wz * wz
                reach = base + sqrt(w2) * react + w2 / two_a
                reach += margin * reach + margin
                if rx * rx + ry * ry + rz * rz >= reach * reach:  # NaN (own state): kept
                    continue
            out.append(NeighbourKinematics(index, (x, y, z), velocity))
        return out


def control_step(
    own: UavKinematics,
    others: Sequence[NeighbourKinematics],
    geometry: SlotGeometry,
    target: TargetPrediction,
    dt: float,
    params: ControlParams,
) -> Setpoint:
    """One control update of the UAV in slot ``geometry.slot``.

    ``others`` are the fresh states of the other UAVs (any order; stale ones left out by
    the caller, or given as the obstacles of :func:`companion.control.silent.silent_obstacles`
    past the plan's slots): those in ``geometry.neighbours`` enter the formation sum, all of
    them the separation keeping, each zone widened by its ``clearance``. ``dt`` is the time
    to the next setpoint, s; it is cut to ``[0, dt_max]``. Never raises on bad numbers: a
    non-finite own state or target gives a HOLD setpoint (zero velocity); a non-finite
    neighbour is dropped and counted.
    """
    p, v, t = own.position, own.velocity, target
    if not (_finite(p) and _finite(v) and _finite(t.position) and _finite(t.velocity)):
        return _hold(own)
    status = SetpointStatus.NOMINAL
    if not dt > 0.0:  # also NaN
        dt = 0.0
        status = SetpointStatus.DEGRADED
    elif dt > params.dt_max:
        dt = params.dt_max
        status = SetpointStatus.DEGRADED

    i = geometry.slot
    offsets = geometry.offsets
    oi = offsets[i]
    qx, qy, qz = p[0] - oi[0], p[1] - oi[1], p[2] - oi[2]
    if params.damp_target:
        wx, wy, wz = v[0] - t.velocity[0], v[1] - t.velocity[1], v[2] - t.velocity[2]
    else:
        wx, wy, wz = v
    law = params.law
    inv_l2 = params.inv_l2
    m = len(offsets)

    fx = fy = fz = 0.0  # formation sum (e_ij terms for log/quadratic, repulsion for apf)
    n_formation = 0
    dropped = 0
    separation = params.separation
    base, react, two_a = params.zone_base, params.reaction_s, 2.0 * params.a_brake
    inside: list[tuple[float, float, float, float]] = []  # (n, depth) of zones we are in
    neighbours = geometry.neighbours
    assembly = params.assembly
    tpx, tpy, tpz = t.position
    for nb in others:
        j = nb.slot
        if j == i:
            continue  # our own state passed back to us: not a neighbour
        pj, vj = nb.position, nb.velocity
        if not (_finite(pj) and _finite(vj)):
            dropped += 1
            continue
        rx, ry, rz = p[0] - pj[0], p[1] - pj[1], p[2] - pj[2]
        if separation:  # the zone: d_sep + reaction and braking distance at closing speed
            r = math.sqrt(rx * rx + ry * ry + rz * rz)
            if r < COINCIDENT_M:
                nx, ny, nz = fallback_direction(offsets, i, j)
            else:
                nx, ny, nz = rx / r, ry / r, rz / r
            vc = (vj[0] - v[0]) * nx + (vj[1] - v[1]) * ny + (vj[2] - v[2]) * nz
            vc = max(vc, 0.0)
            zone = base + nb.clearance + vc * react + vc * vc / two_a
            if r < zone:
                inside.append((nx, ny, nz, zone - r))
        if j not in neighbours or not 0 <= j < m:
            continue
        n_formation += 1
        if law is Law.APF:
            r = math.sqrt(rx * rx + ry * ry + rz * rz)
            if r < params.apf_d0:
                if r < COINCIDENT_M:
                    rx, ry, rz = fallback_direction(offsets, i, j)
                    r = 1.0
                    re = APF_MIN_RANGE_M
                else:
                    re = max(r, APF_MIN_RANGE_M)
                g = params.apf_kr * (1.0 / re - 1.0 / params.apf_d0) / (re * re * r)
                fx += g * rx
                fy += g * ry
                fz += g * rz
        else:
            oj = offsets[j]
            ex = qx - (pj[0] - oj[0])
            ey = qy - (pj[1] - oj[1])
            ez = qz - (pj[2] - oj[2])
            if law is Law.LOG:
                g = 1.0 / (1.0 + (ex * ex + ey * ey + ez * ez) * inv_l2)
                fx += g * ex
                fy += g * ey
                fz += g * ez
            else:
                fx += ex
                fy += ey
                fz += ez
    if dropped:
        status = SetpointStatus.DEGRADED

    k2 = params.k2
    if law is Law.APF:
        ka = params.apf_ka
        ux = -ka * (qx - t.position[0]) + fx - k2 * wx
        uy = -ka * (qy - t.position[1]) + fy - k2 * wy
        uz = -ka * (qz - t.position[2]) + fz - k2 * wz
    else:
        k1 = params.k1
        ux = -k1 * fx - k2 * wx
        uy = -k1 * fy - k2 * wy
        uz = -k1 * fz - k2 * wz
        if geometry.is_leader or (n_formation == 0 and params.orphan_tracks_slot):
            kp = params.kp
            ux -= kp * (qx - t.position[0])
            uy -= kp * (qy - t.position[1])
            uz -= kp * (qz - t.position[2])
    im = params.inv_mass
    ax, ay, az = ux * im, uy * im, uz * im
    if assembly:  # far from the slot: blend toward the straight approach
        sx, sy, sz = qx - tpx, qy - tpy, qz - tpz
        d = math.sqrt(sx * sx + sy * sy + sz * sz)
        b = _handover(d, params)
        if b > 0.0:
            c = min(params.asm_speed, params.asm_k_approach * d) / d
            kv = params.asm_k_velocity
            tv = t.velocity
            ax += b * (kv * (tv[0] - c * sx - v[0]) - ax)
            ay += b * (kv * (tv[1] - c * sy - v[1]) - ay)
            az += b * (kv * (tv[2] - c * sz - v[2]) - az)
    a_max = params.a_max
    an = math.sqrt(ax * ax + ay * ay + az * az)
    if an > a_max:
        c = a_max / an
        ax, ay, az, an = ax * c, ay * c, az * c, a_max

    if inside:
        sx, sy, sz = _separation_push((ax, ay, az), inside, params)
        if a_max < math.inf:
            sn = math.sqrt(sx * sx + sy * sy + sz * sz)
            if sn > a_max:
                c = a_max / sn
                sx, sy, sz, sn = sx * c, sy * c, sz * c, a_max
            room = a_max - sn
            if an > room:
                c = room / an
                ax, ay, az = ax * c, ay * c, az * c
        ax += sx
        ay += sy
        az += sz

    h = setpoint_horizon(dt, params.lag)
    vx, vy, vz = v[0] + ax * h, v[1] + ay * h, v[2] + az * h
    v_max = params.v_max
    vn2 = vx * vx + vy * vy + vz * vz
    if vn2 > v_max * v_max:
        c = v_max / math.sqrt(vn2)
        vx, vy, vz = vx * c, vy * c, vz * c
    yaw = face_target_yaw(p[0] - t.position[0], p[1] - t.position[1], own.yaw)
    if not (math.isfinite(vx + vy + vz) and math.isfinite(ax + ay + az)):
        return _hold(own)  # overflow of a law without limits: never send it
    return Setpoint((vx, vy, vz), yaw, (ax, ay, az), status, dropped)
