"""A fault proxy for a TCP link (a Zenoh session to its router), in user space.

The kernel here has no netem, so the faults of a field network are played by a proxy that
a process connects to instead of the router::

    proxy = LinkFault.start(upstream=("127.0.0.1", 7447))    # listens on a free port
    # the companion connects to tcp/127.0.0.1:<proxy.port> instead of the router
    proxy.shape(delay_s=0.2, jitter_s=0.05)    # one way, each direction
    proxy.shape(rate_bps=64_000)               # a 64 kbit/s link, each direction
    proxy.stall(5.0)                           # a partition: nothing passes for 5 s
    proxy.reset()                              # every connection cut (TCP RST)
    proxy.close()

Bytes keep their order (TCP cannot reorder): a chunk read at ``t`` leaves at ``max(t +
delay + U(-jitter, +jitter), the previous chunk's departure) + size / rate``, on the shape
of the link while it waits (a link that heals drains its queue at once, as a radio back in
range does; a capped link reads at most 50 ms of its rate at a time). At most
``buffer_bytes`` (64 KiB) wait per direction, as in a real link's queue: beyond that the
proxy stops reading, the sender's TCP window closes and Zenoh drops what it may drop
(its stream messages), rather than a backlog of minutes building up. A stall holds
every byte read (both ways) and accepts new connections without forwarding them until it
ends, as a partition does to a TCP link: what was sent arrives late, or the session's
lease expires first and Zenoh reconnects. ``infoswarm netfault`` runs one from the command
line (:func:`main`). Seeded jitter (``seed``) makes a run repeatable.

:class:`DatagramCut` does the same for a UDP link (MAVLink between a companion and its
vehicle): a relay that cuts both ways for a time.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import random
import socket
import struct
import threading
import time
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

CHUNK = 64 * 1024
MIN_CHUNK = 256  # bytes read at least at once on a capped link


@dataclass
class Shape:
    delay_s: float = 0.0
    jitter_s: float = 0.0
    rate_bps: float | None = None  # None: no cap

    def __post_init__(self) -> None:
        if self.delay_s < 0 or self.jitter_s < 0 or self.jitter_s > self.delay_s:
            raise ValueError(f"delay_s {self.delay_s} and jitter_s {self.jitter_s} must be "
                             ">= 0 with jitter_s <= delay_s")
        if self.rate_bps is not None and self.rate_bps <= 0:
            raise ValueError(f"rate_bps {self.rate_bps} must be > 0 (or None: no cap)")


@dataclass
class _Pipe:
    """One direction of one connection: chunks and the time each may leave."""

    writer: asyncio.StreamWriter
    queue: asyncio.Queue[tuple[float, float, bytes] | None] = field(
        default_factory=asyncio.Queue)  # (read at, jitter draw in [-1, 1], bytes)
    last_out: float = 0.0
    queued: int = 0  # bytes read and not yet written


@dataclass
class Stats:
    connections: int = 0
    resets: int = 0
    bytes_up: int = 0  # client -> upstream
    bytes_down: int = 0


class LinkFault:
    """A TCP proxy on 127.0.0.1 in front of ``upstream``, with settable faults (thread-safe:
    every method may be called from any thread)."""

    def __init__(self, upstream: tuple[str, int], listen_port: int = 0, seed: int = 0,
                 buffer_bytes: int = 64 * 1024) -> None:
        self.upstream = upstream
        self.buffer_bytes = buffer_bytes  # held per direction; beyond it, TCP backpressure
        self._listen_port = listen_port
        self._rng = random.Random(seed)
        self._shape = Shape()
        self._stalled_until = 0.0
        self._stall_forever = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="netfault",
                                        daemon=True)
        self._server: asyncio.Server | None = None
        self._conns: set[tuple[asyncio.StreamWriter, asyncio.StreamWriter]] = set()
        self.stats = Stats()
        self.port = 0

    @classmethod
    def start(cls, upstream: tuple[str, int], listen_port: int = 0, seed: int = 0,
              buffer_bytes: int = 64 * 1024) -> LinkFault:
        proxy = cls(upstream, listen_port, seed, buffer_bytes)
        proxy._thread.start()
        proxy._call(proxy._serve())
        return proxy

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint to connect to instead of the upstream."""
        return f"tcp/127.0.0.1:{self.port}"

    # ---- the faults ----------------------------------------------------------------------

    def shape(self, delay_s: float = 0.0, jitter_s: float = 0.0,
              rate_bps: float | None = None) -> None:
        """Delay (one way, each direction), jitter (uniform +-) and a bandwidth cap from now
        on; ``shape()`` restores a clean link."""
        self._shape = Shape(delay_s, jitter_s, rate_bps)

    def stall(self, seconds: float | None) -> None:
        """Hold every byte for ``seconds`` (None: until :meth:`heal`): a partition."""
        if seconds is None:
            self._stall_forever = True
        else:
            self._stalled_until = time.monotonic() + seconds

    def heal(self) -> None:
        self._stall_forever = False
        self._stalled_until = 0.0

    @property
    def stalled(self) -> bool:
        return self._stall_forever or time.monotonic() < self._stalled_until

    def reset(self) -> int:
        """Cut every connection now with a TCP RST; the number cut."""
        return int(self._call(self._reset()))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._call(self._shutdown())
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        self._loop.close()

    # ---- the event loop's side ---------------------------------------------------------

    def _call(self, coro: Coroutine[Any, Any, Any]) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout=10.0)

    async def _serve(self) -> None:
        self._server = await asyncio.start_server(self._accept, "127.0.0.1", self._listen_port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _accept(self, c_reader: asyncio.StreamReader, c_writer: asyncio.StreamWriter
                      ) -> None:
        while self.stalled:  # a partition: the connection waits, nothing reaches upstream
            await asyncio.sleep(0.02)
        try:
            u_reader, u_writer = await asyncio.open_connection(*self.upstream)
        except OSError:
            _abort(c_writer)
            return
        self.stats.connections += 1
        pair = (c_writer, u_writer)
        self._conns.add(pair)
        up, down = _Pipe(u_writer), _Pipe(c_writer)
        tasks = [asyncio.ensure_future(t) for t in (
            self._read(c_reader, up, True), self._write(up),
            self._read(u_reader, down, False), self._write(down))]
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in tasks:
            t.cancel()
        self._conns.discard(pair)
        for w in pair:
            _abort(w)

    async def _read(self, reader: asyncio.StreamReader, pipe: _Pipe, up: bool) -> None:
        while True:
            while pipe.queued >= self.buffer_bytes:  # a slow link's buffer is full: the
                await asyncio.sleep(0.005)  # sender's TCP blocks, Zenoh drops what it may
            rate = self._shape.rate_bps
            # a capped link takes at most 50 ms of its time per read, so that a chunk
            # leaves as the bytes would, not all at once after seconds
            size = CHUNK if rate is None else max(MIN_CHUNK, min(CHUNK, int(rate / 8 * 0.05)))
            data = await reader.read(size)
            if not data:
                return
            pipe.queued += len(data)
            if up:
                self.stats.bytes_up += len(data)
            else:
                self.stats.bytes_down += len(data)
            # the jitter's draw now (seeded, in order), its size and the rest of the shape
            # when the chunk leaves: a link that heals drains its queue at once
            await pipe.queue.put((time.monotonic(), self._rng.uniform(-1.0, 1.0), data))

    def _departure(self, pipe: _Pipe, arrived: float, u: float, size: int) -> float:
        """When a chunk read at ``arrived`` leaves, on the link's shape now: after its
        delay (and jitter ``u`` in [-1, 1] of the jitter), after the previous chunk, plus
        its time on the wire at the rate."""
        s = self._shape
        start = max(arrived + s.delay_s + u * s.jitter_s, pipe.last_out)
        return start + (0.0 if s.rate_bps is None else 8 * size / s.rate_bps)

    async def _write(self, pipe: _Pipe) -> None:
        while True:
            item = await pipe.queue.get()
            if item is None:
                return
            arrived, u, data = item
            while True:
                wait = self._departure(pipe, arrived, u, len(data)) - time.monotonic()
                if self.stalled:
                    wait = max(wait, 0.02)
                if wait <= 0:
                    break
                await asyncio.sleep(min(wait, 0.05))  # the shape may change meanwhile
            pipe.last_out = max(time.monotonic(), pipe.last_out)
            pipe.writer.write(data)
            await pipe.writer.drain()
            pipe.queued -= len(data)

    async def _reset(self) -> int:
        n = len(self._conns)
        for pair in list(self._conns):
            for w in pair:
                _abort(w)
        self._conns.clear()
        self.stats.resets += n
        return n

    async def _shutdown(self) -> None:
        if self._server is not None:
            self._server.close()
        await self._reset()
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)  # none left for a closed loop


class DatagramCut:
    """A UDP relay that can cut a MAVLink link (both ways) for a time, in user space.

    The mock vehicle sends to a fixed port and answers whoever talks to it, as PX4 SITL
    does; the relay takes that port (``listen_port``) and hands every datagram on to the
    companion's port (``to_port``) from a socket of its own, whose address the companion
    then answers; what the companion sends goes back to the vehicle from ``listen_port``.
    Bytes pass unchanged (a signed link stays signed). :meth:`cut` drops every datagram,
    both ways, for a time, as a radio out of range does (the mock's own ``cut`` does the
    same inside its process; this one works on any process's link, from outside)::

        relay = DatagramCut.start(listen_port=mav_base + i, to_port=companion_port)
        relay.cut(3.0)
        relay.close()
    """

    def __init__(self, listen_port: int, to_port: int, host: str = "127.0.0.1") -> None:
        self._host = host
        self.to_port = to_port
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind((host, listen_port))
        self._companion_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._companion_side.bind((host, 0))
        for s in (self._vehicle_side, self._companion_side):
            s.settimeout(0.05)
        self._vehicle: tuple[str, int] | None = None  # the vehicle's address, once heard
        self._cut_until = 0.0
        self._running = True
        self.dropped = 0
        self.passed = 0
        self._threads = [threading.Thread(target=self._pump, args=(a, b), daemon=True,
                                          name=f"datagram-cut-{n}")
                         for n, (a, b) in enumerate(((self._vehicle_side, True),
                                                     (self._companion_side, False)))]

    @classmethod
    def start(cls, listen_port: int, to_port: int, host: str = "127.0.0.1") -> DatagramCut:
        relay = cls(listen_port, to_port, host)
        for t in relay._threads:
            t.start()
        return relay

    def cut(self, seconds: float) -> None:
        """Drop every datagram, both ways, for ``seconds`` from now."""
        self._cut_until = time.monotonic() + seconds

    def heal(self) -> None:
        self._cut_until = 0.0

    @property
    def is_cut(self) -> bool:
        return time.monotonic() < self._cut_until

    def close(self) -> None:
        self._running = False
        for t in self._threads:
            t.join(timeout=2.0)
        for s in (self._vehicle_side, self._companion_side):
            s.close()

    def _pump(self, sock: socket.socket, from_vehicle: bool) -> None:
        while self._running:
            try:
                data, addr = sock.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            if from_vehicle:
                self._vehicle = addr
            if self.is_cut:
                self.dropped += 1
                continue
            try:
                if from_vehicle:
                    self._companion_side.sendto(data, (self._host, self.to_port))
                elif self._vehicle is not None:
                    self._vehicle_side.sendto(data, self._vehicle)
                self.passed += 1
            except OSError:  # nobody listens yet (ICMP unreachable): a datagram lost
                self.dropped += 1


def _abort(writer: asyncio.StreamWriter) -> None:
    """Close with a TCP RST (SO_LINGER 0), as a cut link or a crashed peer does."""
    sock = writer.get_extra_info("socket")
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    transport = writer.transport
    with contextlib.suppress(Exception):
        transport.abort()


def main(argv: list[str] | None = None) -> int:
    """``python -m sim_bridge.netfault --upstream HOST:PORT [--listen PORT] [--delay-ms ..]``:
    a proxy with a fixed shape until Ctrl-C (drills by hand)."""
    p = argparse.ArgumentParser(prog="netfault", description=__doc__.split("\n")[0])
    p.add_argument("--upstream", required=True, help="HOST:PORT of the router")
    p.add_argument("--listen", type=int, default=0, help="port on 127.0.0.1 (0: free)")
    p.add_argument("--delay-ms", type=float, default=0.0)
    p.add_argument("--jitter-ms", type=float, default=0.0)
    p.add_argument("--rate-kbit", type=float, default=None)
    args = p.parse_args(argv)
    host, port = args.upstream.rsplit(":", 1)
    proxy = LinkFault.start((host, int(port)), args.listen)
    proxy.shape(args.delay_ms / 1e3, args.jitter_ms / 1e3,
                None if args.rate_kbit is None else args.rate_kbit * 1e3)
    print(f"proxy {proxy.endpoint} -> {args.upstream}", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        proxy.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
