"""The operator's commands on the wire: one command, re-sent until every UAV answered.

One path for every operator front end (``infoswarm hold`` in a terminal, the web
console's buttons): the command goes straight to the companions as sender ``operator``
(so it works even when the ground service is gone), on ``cmd/all`` or ``cmd/<id>``, and
is put again with the same id every :data:`RESEND_S` until every expected UAV answered or
the deadline passed; a companion carries a command out once and answers a repeat with its
first result. The ground service hears a command on ``cmd/all`` too and follows.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from protocol.keys import OPERATOR
from protocol.messages import Ack, AckResult, Command, CommandKind, new_command_id
from protocol.receive import Received
from protocol.transport import Publisher, Transport

RESEND_S = 0.5


@dataclass
class Outcome:
    """What became of one operator command."""

    command: Command
    expected: set[int]
    acks: dict[int, Ack] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.expected) and all(
            u in self.acks and self.acks[u].result is AckResult.ACCEPTED for u in self.expected
        )

    @property
    def answered(self) -> bool:
        return self.expected <= set(self.acks)


class OperatorLink:
    """An open transport as sender ``operator``: acknowledgements and liveliness watched
    once, commands sent by :meth:`send` (blocking; call it from one thread at a time or
    from several, it is thread-safe)."""

    def __init__(self, transport: Transport) -> None:
        if transport.sender != OPERATOR:
            raise ValueError("the operator's transport must be opened as 'operator'")
        self.transport = transport
        self._lock = threading.Lock()
        self._waiting: dict[str, Outcome] = {}
        self._listeners: dict[str, Callable[[Ack], None]] = {}
        self._pubs: dict[int | None, Publisher[Command]] = {}
        keys = transport.keys
        self._sub = transport.subscribe(keys.all_acks, Ack, self._on_ack)
        self._alive = transport.watch_alive(keys.all_alive_uavs, lambda c: None)

    def _on_ack(self, msg: Received[Ack]) -> None:
        body = msg.body
        with self._lock:
            out = self._waiting.get(body.command_id)
            if out is None or body.uav_id in out.acks:
                return
            out.acks[body.uav_id] = body
            listener = self._listeners.get(body.command_id)
        if listener is not None:
            listener(body)

    def alive_uavs(self) -> frozenset[int]:
        return self._alive.alive_uavs()

    def _publisher(self, uav_id: int | None) -> Publisher[Command]:
        with self._lock:
            pub = self._pubs.get(uav_id)
            if pub is None:
                keys = self.transport.keys
                key = keys.command_all if uav_id is None else keys.command(uav_id)
                pub = self._pubs[uav_id] = self.transport.publisher(key, Command)
            return pub

    def send(self, kind: CommandKind, uav_id: int | None, wait_s: float,
             on_ack: Callable[[Ack], None] | None = None,
             on_sent: Callable[[Outcome], None] | None = None) -> Outcome:
        """Send ``kind`` to ``uav_id`` (None: all alive UAVs) until every UAV answered or
        ``wait_s`` passed; ``on_sent`` sees the outcome before the first put, ``on_ack``
        each acknowledgement as it arrives (Zenoh's thread)."""
        deadline = time.monotonic() + wait_s
        while uav_id is None and time.monotonic() < deadline and not self.alive_uavs():
            time.sleep(0.05)
        cmd = Command(command_id=new_command_id(), kind=kind, uav_id=uav_id)
        expected = {uav_id} if uav_id is not None else set(self.alive_uavs())
        out = Outcome(cmd, expected)
        with self._lock:
            self._waiting[cmd.command_id] = out
            if on_ack is not None:
                self._listeners[cmd.command_id] = on_ack
        if on_sent is not None:
            on_sent(out)
        pub = self._publisher(uav_id)
        try:
            pub.wait_matched(max(0.0, deadline - time.monotonic()))
            next_put = 0.0
            while time.monotonic() < deadline:
                with self._lock:
                    if out.answered:
                        break
                if time.monotonic() >= next_put:
                    pub.put(cmd)  # the same id again: answered once by each companion
                    next_put = time.monotonic() + RESEND_S
                time.sleep(0.02)
        finally:
            with self._lock:
                self._waiting.pop(cmd.command_id, None)
                self._listeners.pop(cmd.command_id, None)
        return out

    def close(self) -> None:
        with self._lock:
            pubs = list(self._pubs.values())
            self._pubs.clear()
        for pub in pubs:
            pub.close()
        self._sub.close()
        self._alive.close()


def operator_command(transport: Transport, kind: CommandKind, uav_id: int | None,
                     wait_s: float) -> Outcome:
    """One command on a fresh link (``infoswarm hold`` etc.)."""
    link = OperatorLink(transport)
    try:
        return link.send(kind, uav_id, wait_s)
    finally:
        link.close()
