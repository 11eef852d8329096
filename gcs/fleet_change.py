"""When the fleet in flight changes, which UAVs the formation should be re-planned for (pure).

A UAV of the plan whose companion is gone (its liveliness lost, its status stale) for
``lost_after_s`` leaves the plan: the others are re-planned at once, so that the formation
keeps the most information the remaining sensors can give. A UAV of the mission that comes
back, airborne and steady, for ``back_after_s`` rejoins it; additions wait at least
``min_interval_s`` after the last re-plan. The two delays are the hysteresis that keeps a
flapping link from churning the formation: a UAV that drops for less than ``lost_after_s``
never leaves, and one that flaps back and forth never stays up long enough to rejoin.
While every planned UAV is silent at once, nobody counts as lost: that is the ground's own
outage (its link or the router down), and re-planning for whoever is heard first would
split the formation for nothing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from pydantic import BaseModel, ConfigDict, Field


class FleetChangeSettings(BaseModel):
    """Re-planning on a changed fleet (issue 9, part 8; beyond the paper)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(default=True, description="re-plan when a UAV is lost or back")
    lost_after_s: float = Field(
        default=1.0, ge=0.0, le=60.0, description="a planned UAV gone this long leaves the "
        "plan (its liveliness goes as its session closes; a frozen one after the 3 s lease)",
    )
    back_after_s: float = Field(
        default=2.0, ge=0.0, le=600.0, description="a UAV back, airborne, this long rejoins "
        "(with min_interval_s: a UAV partitioned for 5 s is back in the plan about 4 s "
        "after the link heals, issue 12's 10 s recovery)",
    )
    min_interval_s: float = Field(
        default=5.0, ge=0.0, le=600.0, description="no UAV rejoins sooner after a re-plan"
    )


@dataclass(frozen=True)
class Presence:
    """What the watch needs to know of a UAV: is its companion there, is it flying."""

    online: bool
    airborne: bool


@dataclass
class FleetChangeWatch:
    settings: FleetChangeSettings
    _down_since: dict[int, float] = field(default_factory=dict)
    _up_since: dict[int, float] = field(default_factory=dict)
    _last_replan: float = -1e18

    def wanted(self, now: float, planned: frozenset[int], members: frozenset[int],
               fleet: Mapping[int, Presence]) -> tuple[tuple[int, ...], str] | None:
        """The UAVs to re-plan for and why, or ``None`` to keep the plan as it is."""
        for uid in members:
            p = fleet.get(uid)
            steady = p is not None and p.online and p.airborne
            if p is not None and p.online:
                self._down_since.pop(uid, None)
            else:
                self._down_since.setdefault(uid, now)
            if steady:
                self._up_since.setdefault(uid, now)
            else:
                self._up_since.pop(uid, None)
        if planned and not any((p := fleet.get(u)) is not None and p.online for u in planned):
            # the whole plan silent at once is the ground's own outage (its link, the
            # router), not UAVs lost: each loss counts from when the ground hears again, so
            # that the first UAV back does not plan the others out (a router restarted
            # after 3 s: the first companion back 0.1 s before the rest re-planned for it
            # alone, and had it worked the others would have waited min_interval_s)
            for uid in planned:
                self._down_since[uid] = now
        if not self.settings.enabled:
            return None
        s = self.settings
        gone = sorted(u for u in planned
                      if u in self._down_since and now - self._down_since[u] >= s.lost_after_s)
        back: list[int] = []
        if now - self._last_replan >= s.min_interval_s:
            back = sorted(u for u in members - planned
                          if u in self._up_since and now - self._up_since[u] >= s.back_after_s)
        if not gone and not back:
            return None
        why = [f"UAV {u} lost" for u in gone] + [f"UAV {u} back" for u in back]
        self._last_replan = now
        return tuple(sorted((planned - set(gone)) | set(back))), ", ".join(why)
