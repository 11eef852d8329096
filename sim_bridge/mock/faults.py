"""Fault injection on one direction of one vehicle's link. Pure: time is passed in, seeded.

A :class:`LinkFaults` sits between a socket and the vehicle (or the vehicle and its socket).
Each datagram offered to it is, in order: dropped while the link is cut, lost with
probability ``loss``, given one flipped byte with probability ``corrupt``, and held for
``delay_s`` before :meth:`LinkFaults.release` hands it on. Datagrams keep their order.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.mock.settings import FaultSettings


@dataclass
class FaultCounters:
    offered: int = 0
    lost: int = 0
    cut: int = 0
    corrupted: int = 0


@dataclass(order=True)
class _Held:
    due: float
    order: int
    data: bytes = field(compare=False)
    address: tuple[str, int] = field(compare=False)


class LinkFaults:
    """Loss, delay, a cut for N seconds and corrupted bytes on one direction of a link."""

    def __init__(self, settings: FaultSettings, rng: np.random.Generator) -> None:
        self.loss = settings.loss
        self.delay_s = settings.delay_s
        self.corrupt = settings.corrupt
        self.cut_until = -np.inf
        self.counters = FaultCounters()
        self._rng = rng
        self._held: list[_Held] = []
        self._order = itertools.count()

    def configure(
        self, loss: float | None = None, delay_s: float | None = None, corrupt: float | None = None
    ) -> None:
        """Change the faults; each argument left out keeps its value."""
        if loss is not None:
            self.loss = _probability("loss", loss)
        if corrupt is not None:
            self.corrupt = _probability("corrupt", corrupt)
        if delay_s is not None:
            if not 0.0 <= delay_s <= 60.0:
                raise ValueError(f"delay_s must be within [0, 60] s, got {delay_s}")
            self.delay_s = delay_s

    def cut(self, now: float, seconds: float) -> None:
        """Drop everything from ``now`` for ``seconds``."""
        if not seconds >= 0:
            raise ValueError(f"a cut lasts >= 0 s, got {seconds}")
        self.cut_until = max(self.cut_until, now + seconds)

    def offer(self, now: float, data: bytes, address: tuple[str, int]) -> None:
        """A datagram enters the link at ``now``."""
        c = self.counters
        c.offered += 1
        if now < self.cut_until:
            c.cut += 1
            return
        if self.loss > 0 and self._rng.random() < self.loss:
            c.lost += 1
            return
        if self.corrupt > 0 and data and self._rng.random() < self.corrupt:
            c.corrupted += 1
            buf = bytearray(data)
            buf[int(self._rng.integers(len(buf)))] ^= 1 << int(self._rng.integers(8))
            data = bytes(buf)
        heapq.heappush(self._held, _Held(now + self.delay_s, next(self._order), data, address))

    def release(self, now: float) -> list[tuple[bytes, tuple[str, int]]]:
        """The datagrams whose delay is over at ``now``, oldest first."""
        out: list[tuple[bytes, tuple[str, int]]] = []
        while self._held and self._held[0].due <= now:
            held = heapq.heappop(self._held)
            out.append((held.data, held.address))
        return out

    @property
    def held(self) -> int:
        return len(self._held)


def _probability(name: str, p: float) -> float:
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
    return p
