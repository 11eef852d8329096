"""The swarm picture: every UAV's newest state, published by the ground service at a low
rate on ``<p>/swarm``, so that a companion hears the UAVs outside its graph without
taking in their 50 Hz states (issue 11: the traffic grows as N k, not N^2).

A companion needs its graph neighbours' states at the control rate (it subscribes to those
keys directly, :mod:`companion.neighbours`) and the others' only for separation keeping,
which a state 100 ms old predicted at its velocity serves (the error is ``a t^2 / 2``, 1.5 cm
at 3 m/s^2). The ground service hears every state anyway; one picture per period is one
message per companion per period whatever the swarm's size.

A UAV that went silent stays in the picture with its last state (its old stamp says how
old): its aircraft is still somewhere, hovering in its autopilot's hold or standing on the
ground, and a companion keeps clear of it (:mod:`companion.control.silent`) and does not
land onto it (:mod:`companion.control.column`). So a companion that starts, or restarts,
after a UAV went silent learns of it too; before, the picture left out a UAV unheard for 2 s,
and only the companions that had heard it kept clear of it.
"""

from __future__ import annotations

import math

from protocol.messages import SwarmPicture, UavState
from protocol.transport import Publisher, Qos, Transport


class SwarmPicturePublisher:
    """Keeps the last state heard from each UAV (:meth:`note`, from the state
    subscription's thread) and publishes them together at most every ``1 / rate_hz``
    (:meth:`publish_due`, from the service's loop): every UAV heard since the service
    started, silent ones too."""

    def __init__(self, transport: Transport, rate_hz: float) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"swarm picture rate {rate_hz} Hz must be positive")
        self._period = 1.0 / rate_hz
        self._pub: Publisher[SwarmPicture] = transport.publisher(
            transport.keys.swarm, SwarmPicture, Qos.STREAM
        )
        self._newest: dict[int, UavState] = {}
        self._last = -math.inf
        self.published = 0

    def note(self, state: UavState) -> None:
        """The state its UAV was last heard with (one thread notes, another publishes:
        dict stores and a copy). The last received, not the newest stamp: a UAV whose
        clock stepped back is still carried as it is now."""
        self._newest[state.uav_id] = state

    def publish_due(self, now: float) -> bool:
        """Publish the picture if a period has passed since the last; True if it did."""
        if now - self._last < self._period * 0.95:  # a loop a little early still counts
            return False
        self._last = now
        states = tuple(sorted(self._newest.copy().values(), key=lambda s: s.uav_id))
        if not states:
            return False
        self._pub.put(SwarmPicture(states=states))
        self.published += 1
        return True

    def close(self) -> None:
        self._pub.close()
