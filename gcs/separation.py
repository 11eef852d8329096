"""Two UAVs closer than d_sep, told to the operator as it happens (pure).

The companions keep their separation themselves (``companion.control``: a braking-distance
zone about every other UAV); the ground watches that they did, because a breach is a
safety failure whatever else goes well, and the operator should hear of it in flight, not
in the summary (which finds the closest approach afterwards, from the log:
:func:`gcs.summary.min_separation`). At each of its ticks the ground hands the newest state
of every UAV to :meth:`SeparationWatch.observe`; each state no older than
``max_age_s`` is carried to the tick's time at its velocity, and every pair of those closer
than ``d_sep_m`` is a breach, unless neither is armed (two aircraft parked close together
are not one). A breach is reported once when it starts, and once when it
ends (the pair ``d_sep_m + clear_m`` apart), with the closest distance seen in between; a
pair whose states go old stays in breach until it is seen apart. The clock is the
caller's.
"""

from __future__ import annotations

from collections.abc import Container, Iterable
from dataclasses import dataclass

import numpy as np

from protocol.messages import UavState


@dataclass(frozen=True)
class Breach:
    """Two UAVs closer than d_sep (``ended``: apart again)."""

    pair: tuple[int, int]  # UAV ids, ascending
    distance_m: float  # now
    closest_m: float  # the smallest since the breach started
    d_sep_m: float
    ended: bool = False

    @property
    def text(self) -> str:
        a, b = self.pair
        if self.ended:
            return (f"UAVs {a} and {b} are apart again ({self.distance_m:.2f} m; they came "
                    f"{self.closest_m:.2f} m apart, d_sep {self.d_sep_m:g} m)")
        return f"UAVs {a} and {b} are {self.distance_m:.2f} m apart (d_sep {self.d_sep_m:g} m)"


class SeparationWatch:
    """Breaches of d_sep between the UAVs whose states it is given (see the module)."""

    def __init__(self, d_sep_m: float, clear_m: float, max_age_s: float) -> None:
        self.d_sep_m, self.clear_m, self.max_age_s = d_sep_m, clear_m, max_age_s
        self._open: dict[tuple[int, int], float] = {}  # pair -> closest so far

    def observe(self, now: float, states: Iterable[UavState],
                armed: Container[int] | None = None) -> list[Breach]:
        """The breaches that started or ended at ``now`` (mission time); ``armed``: the
        UAVs armed now (None: every one counts as armed)."""
        fresh = [s for s in states if abs(now - s.stamp) <= self.max_age_s]
        out: list[Breach] = []
        if len(fresh) < 2 and not self._open:
            return out
        ids = [s.uav_id for s in fresh]
        p = np.array([s.position for s in fresh], dtype=float).reshape(-1, 3)
        v = np.array([s.velocity for s in fresh], dtype=float).reshape(-1, 3)
        age = now - np.array([s.stamp for s in fresh], dtype=float)
        here = p + v * age[:, None]
        d = np.sqrt(((here[:, None, :] - here[None, :, :]) ** 2).sum(axis=2))
        index = {u: k for k, u in enumerate(ids)}
        for j, k in zip(*np.nonzero(np.triu(d < self.d_sep_m, 1)), strict=True):
            pair = (min(ids[j], ids[k]), max(ids[j], ids[k]))
            if armed is not None and pair[0] not in armed and pair[1] not in armed:
                continue
            dist = float(d[j, k])
            if pair in self._open:
                self._open[pair] = min(self._open[pair], dist)
            else:
                self._open[pair] = dist
                out.append(Breach(pair, dist, dist, self.d_sep_m))
        for pair, closest in list(self._open.items()):
            j, k = index.get(pair[0]), index.get(pair[1])
            if j is None or k is None:
                continue  # not both seen now: still in breach until they are seen apart
            dist = float(d[j, k])
            if dist >= self.d_sep_m + self.clear_m:
                del self._open[pair]
                out.append(Breach(pair, dist, closest, self.d_sep_m, ended=True))
        return out

    @property
    def in_breach(self) -> frozenset[tuple[int, int]]:
        return frozenset(self._open)
