"""Which other UAVs can change a UAV's control step, and for how long the far ones cannot.

A companion hears every UAV of the swarm (its graph neighbours directly, the others from the
ground's 10 Hz swarm picture), and the law's separation keeping looks at all of them; most of
a large swarm is far away (issue 11). :class:`OthersScreen` leaves out, before their
kinematics are built, every UAV too far to open a separation zone at their relative speed;
exact: the step on what it keeps is the step on every state.

At 48 UAVs that is 47 states judged every tick, in plain floats. Most of them are the
picture's, which change five times more slowly than the ticks come. :class:`ScreenMemory`
keeps, between two full screens, the UAVs left out by at least a skin (``SKIN_M``) and by
how much the nearest of them was outside its zone (the *slack*). While those states are the
same objects and this UAV has not moved or turned far enough to eat the slack, they are
still out, and a tick judges only the others. This is a neighbour list with a skin, as in
molecular dynamics (Verlet, Phys. Rev. 159, 98, 1967), kept for as long as the slack there
is allows rather than for a time a speed limit allows: the bound below holds whatever the
speeds.

The bound. A UAV ``j`` left out at ``t0``, when this UAV was at ``p0`` with velocity
``v0``, was at distance ``r0 >= reach(w0) + s`` (``w0 = |u_j - v0|``, ``s >= S`` the slack).
At ``t >= t0`` its prediction has moved at most ``|u_j| (t - t0)`` and this UAV ``|p - p0|``,
so its distance is at least ``r0 - |p - p0| - U (t - t0)``; its relative speed is at most
``w0 + |v - v0|``, and the zone ``reach(w) = base + w t_react + w^2 / (2 a)`` grows with it by
at most ``dv t_react + (2 W dv + dv^2) / (2 a)`` (``dv = |v - v0|``, ``U`` and ``W`` the largest
``|u_j|`` and ``w0`` of those left out). While the sum of the three stays below ``S``, every
UAV left out is still outside its zone, and the full screen would leave it out again.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from companion.control.types import (
    ControlParams,
    HeardState,
    NeighbourKinematics,
    SlotGeometry,
    UavKinematics,
    Vec3,
)

SKIN_M = 1.0
"""Only the UAVs at least this far outside their zones are remembered as out; the nearer
ones are judged every tick with the neighbours. A skin of 1 m lasts five ticks at 5 m/s of
this UAV's and 5 m/s of theirs, which is as long as a picture's states last; a memory whose
slack was that of the nearest UAV left out would end on the next tick whenever one sat by
its zone's edge, as in a dense swarm one always does. A tuning value (project choice)."""

SKIN_EPS = 1e-6
"""Slack (m, and relative to the slack) the bound keeps beyond rounding, which at these
distances is below 1e-12 m."""


class ScreenMemory:
    """What the last full screen of one UAV left out, for :meth:`OthersScreen.select` to
    reuse while it provably holds (the module's bound). One per UAV, on the thread that
    steps it; ``full`` and ``reused`` count the ticks of each kind."""

    __slots__ = ("_candidates", "_context", "_dv_scale", "_keys", "_out_ids", "_out_states",
                 "_p0", "_slack", "_slots", "_t0", "_u_max", "_v0", "_w_max", "full", "reused")

    def __init__(self) -> None:
        self._keys: tuple[int, ...] | None = None  # heard's ids at the full screen; None: empty
        self._context: tuple[object, ...] = ()
        self._slots: Mapping[int, int] | None = None
        self._out_ids: tuple[int, ...] = ()
        self._out_states: tuple[HeardState, ...] = ()
        self._candidates: tuple[int, ...] = ()  # heard's ids judged every tick, in its order
        self._t0 = 0.0
        self._p0: Vec3 = (0.0, 0.0, 0.0)
        self._v0: Vec3 = (0.0, 0.0, 0.0)
        self._slack = 0.0
        self._u_max = 0.0
        self._w_max = 0.0
        self._dv_scale = 0.0
        self.full = 0
        self.reused = 0

    def forget(self) -> None:
        self._keys = None
        self._out_ids, self._out_states = (), ()

    def _reusable(self, screen: OthersScreen, heard: Mapping[int, HeardState],
                  slots: Mapping[int, int], beyond: int, now: float) -> bool:
        if self._keys is None or screen._context(beyond) != self._context:
            return False
        if slots is not self._slots and slots != self._slots:
            return False
        if tuple(heard) != self._keys:  # one came, one went stale: screen again
            return False
        if tuple(map(heard.__getitem__, self._out_ids)) != self._out_states:
            return False  # a new picture: those states moved
        elapsed = now - self._t0
        if not elapsed >= 0.0:
            return False
        (px, py, pz), (vx, vy, vz) = screen._p, screen._v
        p0, v0 = self._p0, self._v0
        dx, dy, dz = px - p0[0], py - p0[1], pz - p0[2]
        ex, ey, ez = vx - v0[0], vy - v0[1], vz - v0[2]
        dv = math.sqrt(ex * ex + ey * ey + ez * ez)
        need = (math.sqrt(dx * dx + dy * dy + dz * dz) + self._u_max * elapsed
                + self._dv_scale * (dv * screen._react + (2.0 * self._w_max * dv + dv * dv)
                                    / screen._two_a))
        return need + SKIN_EPS * (1.0 + self._slack) <= self._slack  # NaN: screen again


class OthersScreen:
    """Which other UAVs can change this UAV's :func:`companion.control.control_step` at
    all, decided before their kinematics are built.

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

    def _context(self, beyond: int) -> tuple[object, ...]:
        """What a screen's verdicts depend on besides the states and this UAV's motion."""
        return (self._slot, self._formation, self._separation, self._base, self._react,
                self._two_a, beyond)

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
               now: float, memory: ScreenMemory | None = None) -> list[NeighbourKinematics]:
        """The UAVs of ``heard`` (by id) that can change the step, each predicted to ``now``
        at its velocity (``p + v max(0, now - stamp)``), in the order of ``heard``. One in
        ``slots`` (id -> slot index) has its slot; another the index ``beyond + id``, past
        the plan's slots (kept clear of, never flown with). One pass, in plain floats: at
        48 UAVs this runs on 47 states every tick. With a ``memory`` (this UAV's, kept
        from tick to tick) the UAVs the last full pass left out are skipped while the
        module's bound says they are still out; the result is the same."""
        own_slot, formation, separation = self._slot, self._formation, self._separation
        px, py, pz = self._p
        vx, vy, vz = self._v
        base, react, two_a, margin = self._base, self._react, self._two_a, self.MARGIN
        isfinite, sqrt = math.isfinite, math.sqrt
        items: Iterable[tuple[int, HeardState]] = heard.items()
        recording = False
        if memory is not None:
            if memory._reusable(self, heard, slots, beyond, now):
                memory.reused += 1
                items = [(uav, heard[uav]) for uav in memory._candidates]
            else:
                memory.full += 1
                recording = True
        out_ids: list[int] = []  # what a full pass with a memory leaves out, and the bound's
        slack, u_max, w_max = math.inf, 0.0, 0.0
        out: list[NeighbourKinematics] = []
        for uav_id, state in items:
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
                w = sqrt(w2)
                reach = base + w * react + w2 / two_a
                reach += margin * reach + margin
                d2 = rx * rx + ry * ry + rz * rz
                if d2 >= reach * reach:  # NaN (own state): kept
                    if recording and (gap := sqrt(d2) - reach) >= SKIN_M:
                        out_ids.append(uav_id)
                        slack = min(slack, gap)
                        u_max = max(u_max, sqrt(ux * ux + uy * uy + uz * uz))
                        w_max = max(w_max, w)
                    continue
            out.append(NeighbourKinematics(index, (x, y, z), velocity))
        if recording and memory is not None:
            if not out_ids:
                memory.forget()
            else:
                keys = tuple(heard)
                left = frozenset(out_ids)
                memory._keys, memory._context, memory._slots = keys, self._context(beyond), slots
                memory._out_ids = tuple(out_ids)
                memory._out_states = tuple(map(heard.__getitem__, out_ids))
                memory._candidates = tuple(u for u in keys if u not in left)
                memory._t0, memory._p0, memory._v0 = now, self._p, self._v
                memory._slack, memory._u_max, memory._w_max = slack, u_max, w_max
                memory._dv_scale = 1.0 + margin  # the margin scales the zone's growth too
        return out
