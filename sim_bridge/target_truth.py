"""The simulated target, moving as in the paper's scenario, and its truth on Zenoh.

The velocity is the scenario's base velocity turned about z by ``A sin(2 pi t / T)``
(:func:`sim_bridge.simulator.scenario.target_track` uses the same law on a fixed grid);
:class:`MovingTarget` integrates it at whatever steps it is asked for (trapezoid), so the
truth publisher can run in real time. ``TruthPublisher`` puts the truth on
``<p>/sim/truth`` as sender ``sim``; the ground service's tracker observes it with noise.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from protocol.messages import TargetEstimate
from protocol.transport import Qos, Transport
from sim_bridge.simulator.scenario import ScenarioSettings

Array = npt.NDArray[np.float64]


def target_velocity(s: ScenarioSettings, t: float) -> Array:
    turn = math.radians(s.heading_amplitude_deg) * math.sin(2 * math.pi * t / s.heading_period_s)
    vx, vy, vz = s.target_velocity_mps
    c, sn = math.cos(turn), math.sin(turn)
    return np.array([c * vx - sn * vy, sn * vx + c * vy, vz])


def start_ramp(t: float, ramp_s: float) -> float:
    """Share of the scenario's velocity ``t`` s after the start: ``(1 - cos(pi t / T)) / 2``
    over ``T = ramp_s``, then 1 (the velocity C1, the acceleration at most v pi / 2T)."""
    if ramp_s <= 0.0 or t >= ramp_s:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * max(0.0, t) / ramp_s)


@dataclass
class MovingTarget:
    """The target's truth: ``advance(t)`` integrates its path up to time ``t`` (s).

    ``ramp_s``: it speeds up from rest over this long (0: the scenario's velocity at once,
    an instant 0.58 m/s, which no target does and a constant-velocity filter lags)."""

    scenario: ScenarioSettings
    start: Array
    ramp_s: float = 0.0
    t: float = 0.0
    position: Array = field(init=False)
    velocity: Array = field(init=False)

    def __post_init__(self) -> None:
        self.position = np.asarray(self.start, dtype=np.float64).copy()
        self.velocity = target_velocity(self.scenario, 0.0) * start_ramp(0.0, self.ramp_s)

    def advance(self, t: float) -> None:
        if t <= self.t:
            return
        v_new = target_velocity(self.scenario, t) * start_ramp(t, self.ramp_s)
        self.position = self.position + 0.5 * (self.velocity + v_new) * (t - self.t)
        self.velocity, self.t = v_new, t


class TruthPublisher:
    """Publishes the moving target's truth at ``rate_hz`` on its own thread.

    The target stays where it starts until :meth:`release` (the demo releases it when the
    formation phase begins, so the swarm takes off about a known point)."""

    def __init__(self, transport: Transport, target: MovingTarget, rate_hz: float = 20.0,
                 clock: Callable[[], float] = time.time) -> None:
        self._pub = transport.publisher(transport.keys.sim_truth, TargetEstimate, Qos.CONTROL)
        self.target = target
        self.rate_hz = rate_hz
        self._clock = clock
        self._stop = threading.Event()
        self._released_at: float | None = None
        self._thread = threading.Thread(target=self._run, name="target truth", daemon=True)

    def start(self) -> TruthPublisher:
        self._thread.start()
        return self

    def release(self) -> None:
        if self._released_at is None:
            self._released_at = self._clock()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._stop.wait(period):
            now = self._clock()
            if self._released_at is not None:
                self.target.advance(now - self._released_at)
            moving = self._released_at is not None
            v = self.target.velocity if moving else np.zeros(3)
            self._pub.put(TargetEstimate(
                position=tuple(float(x) for x in self.target.position),
                velocity=tuple(float(x) for x in v),
                stamp=now,
            ))

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._pub.close()
