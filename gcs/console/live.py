"""The live console beside a running ground service.

:class:`LiveFeed` is the read-only hook on the mission loop: after each tick
:meth:`LiveFeed.offer` takes, at the push rate and only while a browser is connected,
an immutable :class:`gcs.console.view.ConsoleInput` from the service (its snapshot, the
tracker's estimate with covariance, the phase changes) and hands it over through a
:class:`gcs.console.channel.LatestValue`. Everything else (the frame, JSON, the sockets)
happens on the console's own thread.

:class:`LiveConsole` puts it together: the feed, an operator session (a second Zenoh
session as sender ``operator``, the same path as ``infoswarm hold``; it also hears the
simulator's truth), the controller and the server. Use it as a context manager around
the mission and pass :meth:`LiveConsole.observe` to :func:`gcs.runner.run_mission`.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.console.channel import LatestValue
from gcs.console.controls import Authenticator, Controller, TokenAuth
from gcs.console.settings import ConsoleSettings
from gcs.console.view import ConsoleInput, TargetView
from gcs.operator_commands import OperatorLink
from protocol.messages import TargetEstimate
from protocol.receive import Received

if TYPE_CHECKING:
    from gcs.console.server import ConsoleServer
    from gcs.service import GroundService
    from protocol.transport import Subscription, Transport

log = logging.getLogger(__name__)


class LiveFeed:
    """The ground service's state, sampled on its loop; read on the console's thread."""

    def __init__(self, push_hz: float) -> None:
        self.period = 1.0 / push_hz
        self.channel: LatestValue[ConsoleInput] = LatestValue()
        self.clients = 0  # set by the server's thread; a plain int read is atomic
        self._next = 0.0
        self._truth_lock = threading.Lock()
        self._truth: tuple[float, float, float] | None = None

    def on_truth(self, msg: Received[TargetEstimate]) -> None:
        with self._truth_lock:
            self._truth = msg.body.position

    def offer(self, service: GroundService) -> None:
        """Called by the mission loop after each tick: cheap, never blocks on a reader."""
        if self.clients <= 0:
            return
        mono = time.monotonic()
        if mono < self._next:
            return
        self._next = mono + self.period
        self.channel.put(self.capture(service))

    def capture(self, service: GroundService) -> ConsoleInput:
        snap = service.snapshot()
        est = service.estimate
        target = None
        if est is not None:
            target = TargetView(np.asarray(est.position, dtype=float),
                                np.asarray(est.velocity, dtype=float),
                                np.asarray(est.covariance, dtype=float)[:3, :3].copy())
        planning = service.planning
        with self._truth_lock:
            truth = self._truth
        return ConsoleInput(
            mode="live",
            mission=service.settings.mission,
            now=snap.now,
            started=snap.started,
            phase=snap.phase.value,
            origin=service.settings.origin,
            plan=snap.plan,
            plan_settings=planning[0] if planning is not None else service.settings.plan,
            target=target,
            truth=truth,
            uavs=snap.uavs,
            online=snap.online,
            events=tuple(service.machine.events),
            notices=snap.notices,
        )


class LiveConsole:
    """The console for one mission: ``with LiveConsole(...) as c: run_mission(...,
    observers=[c.observe])``."""

    def __init__(self, settings: ConsoleSettings, operator_transport: Transport,
                 auth: Authenticator | None = None) -> None:
        from gcs.console.server import ConsoleServer, LiveSource

        self.settings = settings
        if auth is None:
            auth = TokenAuth(settings.token) if settings.token else TokenAuth()
        self.auth: Authenticator = auth
        self.feed = LiveFeed(settings.push_hz)
        self.link = OperatorLink(operator_transport)
        self._truth_sub: Subscription[Any] = operator_transport.subscribe(
            operator_transport.keys.sim_truth, TargetEstimate, self.feed.on_truth)
        self.controller = Controller(self.link, settings.command_wait_s,
                                     clock=operator_transport.clock)  # mission time
        source = LiveSource(self.feed, self.controller.book, settings)
        source.mission = operator_transport.keys.mission
        self.server: ConsoleServer = ConsoleServer(settings, source, auth=self.auth,
                                                   controller=self.controller)

    def observe(self, service: GroundService) -> None:
        self.feed.offer(service)

    @property
    def url(self) -> str:
        return self.server.url

    def login_url(self) -> str:
        """The page's address with the token in the fragment (never sent to the server)."""
        token = getattr(self.auth, "token", None)
        return self.url + (f"#token={token}" if token else "")

    def start(self) -> LiveConsole:
        self.server.start()
        return self

    def close(self) -> None:
        self.server.stop()
        self.controller.close()
        self._truth_sub.close()
        self.link.close()

    def __enter__(self) -> LiveConsole:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
