"""Helpers for tests and drills on one machine: free ports, loopback sessions, waiting.

Used by this project's tests (and welcome in the companion's and ground service's):
sessions on 127.0.0.1 with explicit endpoints and no scouting, every one closed by
:meth:`LoopbackNet.close_all` even when a test fails, and a wait-for-condition with a
deadline instead of fixed sleeps.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import TypeVar

from protocol.keys import MissionKeys
from protocol.receive import ReceiveSettings
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

T = TypeVar("T")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_for(
    condition: Callable[[], T | None],
    timeout: float = 5.0,
    every: Callable[[], object] | None = None,
    poll_s: float = 0.005,
) -> T:
    """Poll ``condition`` until it returns something truthy (returned) or ``timeout`` s pass
    (:class:`TimeoutError`). ``every`` runs before each poll (e.g. publish again until a
    subscriber that was just declared is matched)."""
    deadline = time.monotonic() + timeout
    while True:
        if every is not None:
            every()
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"condition not met within {timeout} s")
        time.sleep(poll_s)


class LoopbackNet:
    """Sessions of one mission around one loopback endpoint; ``close_all`` closes them all.

    The first session ``listen``\\ s on ``endpoint`` (a peer, or the router), the others
    ``connect`` to it.
    """

    def __init__(self, keys: MissionKeys, receive: ReceiveSettings | None = None) -> None:
        self.keys = keys
        self.receive = receive
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.opened: list[Transport] = []

    def listener(self, sender: str | None, mode: ZenohMode = ZenohMode.PEER) -> Transport:
        return self.open(ZenohSettings(mode=mode, listen=(self.endpoint,)), sender)

    def connector(self, sender: str | None, mode: ZenohMode = ZenohMode.PEER) -> Transport:
        return self.open(ZenohSettings(mode=mode, connect=(self.endpoint,)), sender)

    def open(self, settings: ZenohSettings, sender: str | None,
             clock: Callable[[], float] = time.time) -> Transport:
        """A session of this mission; ``clock``: its computer's wall clock (a test may
        set it off to play a computer whose clock disagrees)."""
        transport = Transport.open(settings, self.keys, sender, receive=self.receive,
                                   clock=clock)
        self.opened.append(transport)
        return transport

    def close_all(self) -> None:
        while self.opened:
            self.opened.pop().close()
