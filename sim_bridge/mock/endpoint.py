"""One vehicle's UDP link: the socket, its faults, framing, signing and the command handler.

Ports as PX4 SITL has them: vehicle ``i`` sends to ``host:(base_port + i)`` until somebody
talks to it, and from then on answers whoever last sent it a valid MAVLink frame (garbage
and refused frames never redirect it). A client listening on ``udpin://0.0.0.0:P+i``
(MAVSDK, pymavlink, MAVProxy, QGroundControl) so finds vehicle ``i`` with no other setting.
With ``base_port = 0`` the vehicle waits for a client to speak first.

As PX4 does, the messages due in one cycle leave in one datagram.
"""

from __future__ import annotations

import errno
import socket
from collections import Counter
from collections.abc import Callable

import numpy as np

from sim_bridge.mock.commands import CommandHandler
from sim_bridge.mock.faults import LinkFaults
from sim_bridge.mock.messages import BUILDERS, Codec, Drop, Geodetic, parse_frames
from sim_bridge.mock.settings import MockSettings
from sim_bridge.mock.signing import Check, Signer, Verifier
from sim_bridge.mock.telemetry import Schedule
from sim_bridge.mock.vehicle import Vehicle

Address = tuple[str, int]
MAX_DATAGRAM = 65535
MAX_READS_PER_WAKE = 256  # datagrams drained per readable event, so one link cannot starve others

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
        key = settings.signing.key
        self.verifier = Verifier(key) if key else None
        signer = Signer(key, settings.signing.link_id) if key else None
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
        self.peer: Address | None = (settings.host, base_port + index) if base_port else None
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
            outcome = self.handler.handle(msg)
            if outcome.dropped is not Drop.NOT_FOR_US:
                self.peer = address  # a valid frame meant for us: answer its sender
            if outcome.dropped is not None:
                self.drops[outcome.dropped] += 1
            if outcome.replies:
                self._send(b"".join(self.codec.pack(m, self._stamp()) for m in outcome.replies))

    # ------------------------------------------------------------ sending

    def send_telemetry(self, now: float) -> None:
        """Send every stream due at ``now``, in one datagram."""
        due = self.schedule.due(now)
        if not due or self.peer is None:
            return
        v, geo = self.vehicle, self.geodetic
        self._send(b"".join(self.codec.pack(BUILDERS[m](v, geo), self._stamp()) for m in due))

    def send_raw(self, data: bytes) -> None:
        """Put bytes on the wire to the client as they are (the harness's bad-bytes fault)."""
        self._send(data)

    def _stamp(self) -> int:
        return self._signing_clock() if self.codec.signer is not None else 0

    def _send(self, data: bytes) -> None:
        if self.peer is not None:
            self.outbound.offer(self.vehicle.time, data, self.peer)
            self._flush(self.vehicle.time)

    def _flush(self, now: float) -> None:
        for data, address in self.outbound.release(now):
            try:
                self.sock.sendto(data, address)
                self.sent_datagrams += 1
            except OSError:  # a full buffer or an unreachable client: the datagram is lost
                self.send_errors += 1
