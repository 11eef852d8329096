"""The separation zone of a loop that runs late: its reaction time widened by its own gaps.

The zone (:mod:`companion.control.law`) is ``d_sep + buffer + v_c t_react + v_c^2 / (2
a_max)``: a pair closing at ``v_c`` is answered within ``t_react``. That holds while the
loop ticks at its rate. On a machine that cannot tick every loop (a companion starved of
CPU; a fleet host flying 48 on two cores, 11-12 setpoints a second with gaps of 0.36 s:
docs/scale.md, "A pair closer than d_sep at 48") the autopilot flies the last setpoint
through each gap, and the pair closes that much farther before either answers. So the
zone's reaction time is::

    t_react' = t_react + min(cap, max(0, g - allowance))

with ``g`` the longest gap between two of this loop's setpoints, held for ``window``
seconds after it ended (then the gaps since count afresh): the gap just past is the best
guess of the next, and holding the longest keeps the zone wide through a stall's run of
slow ticks. ``allowance`` is the gap that ``t_react`` already allows for (at least a
period; 0.1 s by default, chosen with ``benchmarks/late_separation.py``: a loop whose late
gaps are 30-80 ms, as in the 24-UAV demo, flies its zone as set, where widening by them
brought the closest pair closer in the benchmark and slowed that demo's formation).
``window = 0`` turns it off. The widening is rounded up to :data:`STEP_S`, so that a loop
holds one :class:`ControlParams` per step, made once, and the loop within its allowance
the settings' own.

Pure: the caller gives the times (seconds on one monotonic clock).
"""

from __future__ import annotations

import dataclasses
import math

from companion.control.types import ControlParams

STEP_S = 0.01
"""The widening is rounded up to a multiple of this, s."""


class LateReaction:
    """The control parameters for this tick of a loop: the settings' own while its gaps
    are within the allowance, the zone's reaction time widened (above) while it runs late."""

    __slots__ = ("_allowance", "_base", "_by_step", "_cap", "_gap", "_gap_at", "_window")

    def __init__(self, params: ControlParams) -> None:
        self._base = params
        self._allowance = max(params.late_allowance, params.period)
        self._window = params.late_window
        self._cap = params.late_cap
        self._gap = 0.0  # the longest gap of the window, s
        self._gap_at = -math.inf  # when it ended
        self._by_step: dict[int, ControlParams] = {0: params}

    @property
    def widening_s(self) -> float:
        """How much the last :meth:`at` widened the reaction time, s (0 within the allowance)."""
        return self._widening(self._gap)

    def at(self, now: float, previous: float | None) -> ControlParams:
        """The parameters for a setpoint at ``now``; ``previous``: when the loop's last
        setpoint went out (None: this is the stream's first, no gap to judge)."""
        if self._window <= 0.0 or not self._base.separation:
            return self._base
        if now - self._gap_at > self._window:
            self._gap = 0.0  # the window's longest gap has aged out
        if previous is not None:
            gap = now - previous
            if gap >= self._gap:
                self._gap, self._gap_at = gap, now
        steps = math.ceil(self._widening(self._gap) / STEP_S - 1e-9)
        params = self._by_step.get(steps)
        if params is None:
            params = dataclasses.replace(
                self._base, reaction_s=self._base.reaction_s + steps * STEP_S)
            self._by_step[steps] = params
        return params

    def _widening(self, gap: float) -> float:
        return min(self._cap, max(0.0, gap - self._allowance))
