"""One vehicle's UDP link: the socket, its faults, framing, signing and the command handler.

Ports as PX4 SITL has them: vehicle ``i`` sends to ``host:(base_port + i)`` until somebody
talks to it, and from then on answers whoever sends it valid MAVLink frames (garbage and
refused frames never redirect it). A client listening on ``udpin://0.0.0.0:P+i`` (MAVSDK,
pymavlink, MAVProxy, QGroundControl) so finds vehicle ``i`` with no other setting. With
``base_port = 0`` the vehicle waits for a client to speak first. Beyond PX4 (whose UDP link
has one partner), telemetry goes to ``host:(base_port + i)`` and to every client heard in
the last ``PEER_TIMEOUT_S``, so that a test can watch next to the companion; replies go to
the client that asked.

As PX4 does, the messages due in one cycle leave in one datagram.
"""

from __future__ import annotations

import errno
import socket
from collections import Counter
from collections.abc import Callable
from itertools import islice

import numpy as np

from sim_bridge.mock.commands import CommandHandler
from sim_bridge.mock.enums import MsgId
from sim_bridge.mock.faults import LinkFaults
from sim_bridge.mock.messages import (
    BUILDERS,
    Codec,
    Drop,
    Geodetic,
    Message,
    build_statustext,
    parse_frames,
)
from sim_bridge.mock.settings import MockSettings
from sim_bridge.mock.signing import Check, Signer, Verifier
from sim_bridge.mock.telemetry import Schedule
from sim_bridge.mock.vehicle import Vehicle

Address = tuple[str, int]
MAX_DATAGRAM = 65535
MAX_READS_PER_WAKE = 256  # datagrams drained per readable event, so one link cannot starve others
PEER_TIMEOUT_S = 5.0  # a client silent this long gets no telemetry, unless it is the only one
MAX_PEERS = 8

_SIGNING_DROPS = {
    Check.UNSIGNED: Drop.UNSIGNED,
    Check.BAD_SIGNATURE: Drop.BAD_SIGNATURE,
    Check.REPLAYED: Drop.REPLAYED,
    Check.STALE_STREAM: Drop.STALE_STREAM,
}


class Endpoint:
    """The UDP face of one :class:`Vehicle`.

    ``signing_clock`` returns the local MAVLink signing timestamp (10 us ticks since 2015);
    it is the only wall-clock input, and only used when a key is set.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        settings: MockSettings,
        index: int,
        base_port: int,
        rng: np.random.Generator,
        signing_clock: Callable[[], int],
    ) -> None:
        self.vehicle = vehicle
        self.index = index
        self.geodetic: Geodetic = (vehicle.home.lat, vehicle.home.lon, vehicle.home.alt)
        key = settings.signing.key_for(index)
        self.verifier = Verifier(key) if key else None
        self._link_id = settings.signing.link_id
        signer = Signer(key, settings.signing.link_id) if key else None
        self.signing_changes = 0
        """SETUP_SIGNING messages obeyed (a key set, changed or removed)."""
        self.codec = Codec(vehicle.sysid, 1, signer)
        self.schedule = Schedule(settings.telemetry)
        self.handler = CommandHandler(vehicle, self.schedule, lambda: self.geodetic)
        self.inbound = LinkFaults(settings.faults, rng)
        self.outbound = LinkFaults(settings.faults, rng)
        self.drops: Counter[Drop] = Counter()
        self.received = Counter[str]()
        self.sent_datagrams = 0
        self.send_errors = 0
        self._signing_clock = signing_clock
        self._default_peer: Address | None = (
            (settings.host, base_port + index) if base_port else None
        )
        self.peers: dict[Address, float] = {}  # client -> vehicle time it was last heard
        self._events_sent = vehicle.event_count
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setblocking(False)
            bind_port = settings.bind_base_port + index if settings.bind_base_port else 0
            self.sock.bind((settings.host, bind_port))
        except OSError:
            self.sock.close()
            raise
        self.address: Address = self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    @property
    def peer(self) -> Address | None:
        """The client heard from last (before any: ``host:(base_port + i)``, if set)."""
        if self.peers:
            return max(self.peers, key=self.peers.__getitem__)
        return self._default_peer

    def destinations(self) -> list[Address]:
        """Where telemetry goes: ``host:(base_port + i)`` (if set) and every client heard in
        the last PEER_TIMEOUT_S, else the newest client (so a lone client that pauses keeps
        its telemetry)."""
        now = self.vehicle.time
        out = [a for a, t in self.peers.items() if now - t <= PEER_TIMEOUT_S]
        if not out and self.peers:
            out = [max(self.peers, key=self.peers.__getitem__)]
        if self._default_peer is not None and self._default_peer not in out:
            out.append(self._default_peer)
        return out

    def _heard(self, address: Address) -> None:
        self.peers[address] = self.vehicle.time
        if len(self.peers) > MAX_PEERS:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]

    def fileno(self) -> int:
        return self.sock.fileno()

    # ------------------------------------------------------------ receiving

    def on_readable(self, now: float) -> None:
        """Drain the socket into the inbound faults, then handle what they let through."""
        for _ in range(MAX_READS_PER_WAKE):
            try:
                data, address = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ECONNREFUSED after an ICMP error: not fatal
                if exc.errno not in (errno.ECONNREFUSED, errno.ECONNRESET):
                    raise
                continue
            self.inbound.offer(now, data, address)
        self.pump(now)

    def pump(self, now: float) -> None:
        """Hand on the datagrams whose faults are over, both ways."""
        for data, address in self.inbound.release(now):
            self.receive(data, address)
        self._flush(now)

    def receive(self, data: bytes, address: Address) -> None:
        """Handle one datagram as received from ``address`` (after the link's faults)."""
        frames, drops = parse_frames(data)
        self.drops.update(drops)
        for frame in frames:
            if self.verifier is not None:
                check = self.verifier.check(frame.raw, self._signing_clock())
                if check is not Check.OK:
                    self.drops[_SIGNING_DROPS[check]] += 1
                    continue
            msg = self.codec.decode(frame)
            if msg is None:
                self.drops[Drop.UNDECODABLE] += 1
                continue
            self.received[msg.get_type()] += 1
            if msg.get_msgId() == MsgId.SETUP_SIGNING:
                self._setup_signing(msg)
                continue
            outcome = self.handler.handle(msg)
            if outcome.dropped is not Drop.NOT_FOR_US:
                self._heard(address)  # a valid frame meant for us: its sender is a client
            if outcome.dropped is not None:
                self.drops[outcome.dropped] += 1
            if outcome.replies:
                replies = b"".join(self.codec.pack(m, self._stamp()) for m in outcome.replies)
                self._send(replies, [address])  # answers go to who asked

    def _setup_signing(self, msg: Message) -> None:
        """SETUP_SIGNING, as PX4 (main, 2026) takes it: a key is set on any link while there
        is none; a change, or an all-zero key and timestamp (signing off), arrives here only
        signed with the current key (the verifier above saw to it); nothing while armed."""
        if msg.target_system not in (0, self.vehicle.sysid):
            self.drops[Drop.NOT_FOR_US] += 1
            return
        if self.vehicle.armed:
            self.drops[Drop.SIGNING_REFUSED] += 1
            return
        key = bytes(msg.secret_key)
        if not any(key) and msg.initial_timestamp == 0:
            self.verifier, self.codec.signer = None, None
        else:
            self.verifier = Verifier(key)
            self.codec.signer = Signer(key, self._link_id)
        self.signing_changes += 1

    # ------------------------------------------------------------ sending

    def send_telemetry(self, now: float) -> None:
        """Send every stream due at ``now`` and the vehicle's new events, in one datagram."""
        v = self.vehicle
        due = self.schedule.due(now)
        fresh = min(v.event_count - self._events_sent, len(v.events))
        new_events = list(islice(reversed(v.events), fresh))[::-1] if fresh else []
        self._events_sent = v.event_count
        to = self.destinations()
        if not to or not (due or new_events):
            return
        msgs: list[Message] = [BUILDERS[m](v, self.geodetic) for m in due]
        msgs += [build_statustext(e) for e in new_events]
        self._send(b"".join(self.codec.pack(m, self._stamp()) for m in msgs), to)

    def send_raw(self, data: bytes) -> None:
        """Put bytes on the wire to the clients as they are (the harness's bad-bytes fault)."""
        self._send(data, self.destinations())

    def _stamp(self) -> int:
        return self._signing_clock() if self.codec.signer is not None else 0

    def _send(self, data: bytes, to: list[Address]) -> None:
        for address in to:
            self.outbound.offer(self.vehicle.time, data, address)
        self._flush(self.vehicle.time)

    def _flush(self, now: float) -> None:
        for data, address in self.outbound.release(now):
            try:
                self.sock.sendto(data, address)
                self.sent_datagrams += 1
            except OSError:  # a full buffer or an unreachable client: the datagram is lost
                self.send_errors += 1
