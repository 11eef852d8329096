"""The companion's failsafe monitors: pure, clock-injected, one per failure of the page.

Each monitor is told the time (``now``, seconds, on the clock its stamps are on) and what was
observed; it keeps only what it needs to remember, and returns a verdict. None of them reads
a clock or does I/O, so each is tested on a virtual clock; the daemon turns verdicts into
lifecycle transitions and autopilot commands (architecture page, "Failsafes"):

- :class:`TargetWatch`: no target estimate for a while: fly about the extrapolated
  estimate for a short time, then hold.
- :class:`GroundWatch`: the ground service's liveliness lost: keep station, then hold,
  then land or return (configurable).
- a neighbour's state stale: left out of the control sum, by
  :func:`companion.inputs.formation_neighbours` (one pass over the states heard).
- :class:`LinkWatch`: the autopilot unheard: stop, report, resume on the operator's rule.
- :func:`pilot_took_over`: the mode changed by another hand: stop commanding, never fight.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from enum import StrEnum
from typing import TypeVar

from companion.settings import FailsafeSettings, GroundLostAction
from protocol.messages import Failsafe

__all__ = [
    "Failsafe",
    "GroundVerdict",
    "GroundWatch",
    "LinkVerdict",
    "LinkWatch",
    "TargetVerdict",
    "TargetWatch",
    "pilot_took_over",
]


# ---- target estimate --------------------------------------------------------------------


class TargetVerdict(StrEnum):
    NONE = "none"  # no estimate was ever received
    FRESH = "fresh"
    EXTRAPOLATING = "extrapolating"  # late: fly about the extrapolated estimate
    LOST = "lost"  # too late: hold


@dataclass(frozen=True)
class TargetWatch:
    settings: FailsafeSettings

    def verdict(self, now: float, stamp: float | None) -> TargetVerdict:
        """``stamp``: when the latest estimate was valid (None: never received)."""
        if stamp is None:
            return TargetVerdict.NONE
        age = now - stamp
        if age <= self.settings.target_fresh_s:
            return TargetVerdict.FRESH
        if age <= self.settings.target_fresh_s + self.settings.target_extrapolate_s:
            return TargetVerdict.EXTRAPOLATING
        return TargetVerdict.LOST


# ---- ground service ---------------------------------------------------------------------


class GroundVerdict(StrEnum):
    PRESENT = "present"
    KEEP_STATION = "keep_station"  # hover where the loss was noticed, finish nothing new
    HOLD = "hold"  # hand the vehicle to the autopilot's hold
    LAND = "land"
    RETURN = "return"


class GroundWatch:
    """Escalates while the ground service's liveliness stays lost."""

    def __init__(self, settings: FailsafeSettings) -> None:
        self._settings = settings
        self._lost_since: float | None = None

    @property
    def lost_since(self) -> float | None:
        return self._lost_since

    def update(self, now: float, alive: bool) -> GroundVerdict:
        if alive:
            self._lost_since = None
            return GroundVerdict.PRESENT
        if self._lost_since is None:
            self._lost_since = now
        lost_for = now - self._lost_since
        s = self._settings
        if lost_for < s.ground_keep_station_s:
            return GroundVerdict.KEEP_STATION
        if lost_for < s.ground_keep_station_s + s.ground_hold_s:
            return GroundVerdict.HOLD
        if s.ground_final_action is GroundLostAction.LAND:
            return GroundVerdict.LAND
        return GroundVerdict.RETURN


# ---- autopilot link ---------------------------------------------------------------------


class LinkVerdict(StrEnum):
    NEVER = "never"  # nothing heard yet
    UP = "up"
    LOST = "lost"


@dataclass(frozen=True)
class LinkWatch:
    settings: FailsafeSettings

    def verdict(self, now: float, last_heard: float | None) -> LinkVerdict:
        """``last_heard``: when the latest message from the autopilot arrived."""
        if last_heard is None:
            return LinkVerdict.NEVER
        if now - last_heard <= self.settings.link_lost_s:
            return LinkVerdict.UP
        return LinkVerdict.LOST


# ---- pilot ------------------------------------------------------------------------------

M = TypeVar("M")


def pilot_took_over(
    now: float,
    observed_mode: M,
    expected_modes: Collection[M],
    last_mode_request_at: float | None,
    grace_s: float,
) -> bool:
    """True when the vehicle is in a mode the companion did not ask for.

    The heartbeat reporting a mode lags the request by up to a heartbeat period, so for
    ``grace_s`` after the companion's own mode request a mismatch is not a takeover.
    An empty ``expected_modes`` means the companion claims no mode (nothing to detect).
    """
    if not expected_modes or observed_mode in expected_modes:
        return False
    return not (last_mode_request_at is not None and now - last_mode_request_at < grace_s)
