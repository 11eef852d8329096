"""The companion's lifecycle: one explicit state machine, its table of allowed transitions.

::

    waiting_for_link --> ready --> armed --> taking_off --> holding <--> in_formation
          ^   |            ^        |  \\___________________________________^   |
          |   +--> holding |        |                                         v
          |   +--> failsafe         +-----> ready (disarmed)        landing --> landed --> ready

``failsafe`` is entered from any airborne phase (autopilot link lost, pilot took over,
ground service gone) and left by the rules in :mod:`companion.failsafe`. A phase on the
ground (ready, armed, landed) goes back to ``waiting_for_link`` when the link is lost.
Every transition is logged and kept, so the daemon can publish it in the UAV's status.

The phases are the protocol's :class:`protocol.messages.Lifecycle` (one schema source: the
status message carries them), named ``Phase`` here; this module owns their transitions.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from companion.errors import LifecycleError
from protocol.messages import Lifecycle as Phase

__all__ = ["AIRBORNE", "ALLOWED", "ON_GROUND", "Lifecycle", "Phase", "Transition"]

log = logging.getLogger(__name__)


ALLOWED: dict[Phase, frozenset[Phase]] = {
    Phase.WAITING_FOR_LINK: frozenset({Phase.READY, Phase.ARMED, Phase.HOLDING, Phase.FAILSAFE}),
    Phase.READY: frozenset({Phase.ARMED, Phase.TAKING_OFF, Phase.WAITING_FOR_LINK}),
    Phase.ARMED: frozenset(
        {Phase.READY, Phase.TAKING_OFF, Phase.IN_FORMATION, Phase.FAILSAFE,
         Phase.WAITING_FOR_LINK}
    ),
    Phase.TAKING_OFF: frozenset(
        {Phase.HOLDING, Phase.IN_FORMATION, Phase.LANDING, Phase.LANDED, Phase.FAILSAFE}
    ),
    # -> landed: the vehicle is on the ground and disarmed (a refused start on the ground)
    Phase.IN_FORMATION: frozenset(
        {Phase.HOLDING, Phase.LANDING, Phase.LANDED, Phase.FAILSAFE}
    ),
    Phase.HOLDING: frozenset({Phase.IN_FORMATION, Phase.LANDING, Phase.LANDED, Phase.FAILSAFE}),
    Phase.LANDING: frozenset({Phase.LANDED, Phase.READY, Phase.HOLDING, Phase.FAILSAFE}),
    Phase.LANDED: frozenset(
        {Phase.READY, Phase.TAKING_OFF, Phase.IN_FORMATION, Phase.WAITING_FOR_LINK}
    ),
    Phase.FAILSAFE: frozenset(
        {Phase.HOLDING, Phase.IN_FORMATION, Phase.LANDING, Phase.LANDED, Phase.READY,
         Phase.WAITING_FOR_LINK}
    ),
}

AIRBORNE: frozenset[Phase] = frozenset(
    {Phase.TAKING_OFF, Phase.IN_FORMATION, Phase.HOLDING, Phase.LANDING}
)
"""Phases in which the vehicle is (or may be) off the ground."""

ON_GROUND: frozenset[Phase] = frozenset({Phase.READY, Phase.ARMED, Phase.LANDED})
"""Phases in which the vehicle stands on the ground (its launch point, for a return)."""


@dataclass(frozen=True)
class Transition:
    previous: Phase
    phase: Phase
    at: float  # the daemon's clock, seconds
    reason: str


Listener = Callable[[Transition], None]


class Lifecycle:
    """The current phase, the time it was entered, and the recent transitions."""

    def __init__(self, now: float, history: int = 32) -> None:
        self._phase = Phase.WAITING_FOR_LINK
        self._since = now
        self._reason = "started"
        self._history: deque[Transition] = deque(maxlen=history)
        self._listeners: list[Listener] = []
        self.transitions = 0

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def since(self) -> float:
        return self._since

    @property
    def reason(self) -> str:
        return self._reason

    @property
    def history(self) -> tuple[Transition, ...]:
        return tuple(self._history)

    def on_transition(self, listener: Listener) -> None:
        self._listeners.append(listener)

    def can(self, phase: Phase) -> bool:
        return phase in ALLOWED[self._phase]

    def to(self, phase: Phase, now: float, reason: str) -> Transition:
        """Enter ``phase``; raises :class:`LifecycleError` if the table does not allow it."""
        if not self.can(phase):
            raise LifecycleError(self._phase.value, phase.value, reason)
        change = Transition(previous=self._phase, phase=phase, at=now, reason=reason)
        self._phase, self._since, self._reason = phase, now, reason
        self._history.append(change)
        self.transitions += 1
        log.info("lifecycle %s -> %s: %s", change.previous, phase, reason)
        for listener in self._listeners:
            listener(change)
        return change
