"""Asking the autopilot for offboard (ArduPilot: GUIDED) until it grants it, or saying why
not (pure: the clock is the caller's).

PX4 grants offboard only to a setpoint stream it has seen for a while (its own examples
stream about 1 s first); a vehicle may want longer. The rule (issue 12):

- the companion keeps streaming whatever the answer, so every retry has a longer lead;
- attempt ``k`` (0-based) is asked once the stream is ``lead_s(k) = offboard_prestream_s *
  lead_growth ** k`` old, and not before ``backoff_s * lead_growth ** (k - 1)`` after the
  previous refusal;
- after ``attempts`` refusals it stops asking and says so plainly: "the autopilot refused
  offboard N times: <its last result>".

With the defaults (0.5 s, x2, 1 s, 3 attempts) the attempts go at 0.5 s, 1.5 s and 3.5 s
of stream: a vehicle that demands 1 s grants the second; one that never grants is given up
on after about 3.5 s, inside the ground service's 5 s acknowledgement timeout, so the
refusal reaches the operator as the answer to its command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field


class ModeKeepingSettings(BaseModel):
    """How the companion asks for offboard (GUIDED) when the autopilot refuses."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    lead_growth: float = Field(
        default=2.0, ge=1.0, le=10.0,
        description="each retry waits for a stream this many times longer than the last "
        "attempt's lead (and backs off this many times longer)",
    )
    backoff_s: float = Field(
        default=1.0, ge=0.0, le=60.0,
        description="the first retry comes at least this long after the first refusal",
    )
    attempts: int = Field(
        default=3, ge=1, le=20,
        description="refusals before the companion stops asking (and says why); 3 attempts "
        "end at 3.5 s of stream, inside the ground's 5 s ack timeout",
    )


@dataclass
class OffboardAttempts:
    """The offboard requests of one formation start (make a new one for the next start)."""

    prestream_s: float
    settings: ModeKeepingSettings
    refusals: int = 0
    last_result: str = ""
    not_before: float = -math.inf
    given_up: str | None = None  # the plain reason, once the bound is reached

    def lead_s(self) -> float:
        """The stream age the next attempt waits for."""
        return self.prestream_s * self.settings.lead_growth ** self.refusals

    def may_ask(self, now: float, stream_since: float | None) -> bool:
        """Whether to ask now, with the stream begun at ``stream_since`` (None: none yet)."""
        if self.given_up is not None or stream_since is None:
            return False
        return now - stream_since >= self.lead_s() and now >= self.not_before

    def refused(self, now: float, result: str) -> str | None:
        """The autopilot refused at ``now`` with ``result``; the plain reason if that was
        the last attempt (then nothing more is asked), else None (a retry is due)."""
        self.refusals += 1
        self.last_result = result
        if self.refusals >= self.settings.attempts:
            self.given_up = f"the autopilot refused offboard {self.refusals} times: {result}"
            return self.given_up
        s = self.settings
        self.not_before = now + s.backoff_s * s.lead_growth ** (self.refusals - 1)
        return None
