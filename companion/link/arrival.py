"""When the datagram just read reached this computer: the kernel's receive stamp.

A fix's boot-time stamp is mapped to our clock by the smallest ``received - boot`` seen over
a window (:mod:`companion.link.boot_clock`), which is the true offset plus the smallest delay
seen between the autopilot's send and our stamp. Stamped when the reading thread gets to the
datagram, that delay includes how long the datagram waited in the socket for a busy
computer: measured at 48 UAVs on the 2-core machine (hosts of 12 companions, their loops
half of the time late), the detections' poses were those of 3.0-4.2 ms before their
exposures, the fixes put that late (with the mock's then fixed send order, docs/mock.md),
and 1.6-1.7 ms with this (docs/perception.md, "The pose at the exposure"). The
kernel stamps each datagram as it arrives (Linux's ``SIOCGSTAMP``: the receive time of the
last datagram read from a socket, on the real-time clock); that instant, carried over to the
reader's clock, is what the mapping needs.

Only a UDP socket has it (the link turns it on when it opens a connection: the first
``SIOCGSTAMP`` does); a serial or TCP link, another system, a datagram that came before
stamping was on, falls back to the read time, as before. Linux turns stamping on a moment
after the first socket asks while no other has it on (``net_enable_timestamp`` defers it to a
work item): a datagram of that moment is stamped when it is asked for, so its arrival is its
read, which is again the fallback's value (tests hold stamping on first:
``companion.testing.kernel_stamping``). A stamp that would put the
arrival in the future or over ``MAX_WAIT_S`` before the read (the real-time clock stepped
between the two) is not used either.
"""

from __future__ import annotations

import errno
import fcntl
import struct
import sys
import time
from collections.abc import Callable

SIOCGSTAMP = 0x8906  # linux/sockios.h: struct timeval of the last packet received
_TIMEVAL = struct.Struct("@ll")  # seconds, microseconds: C longs, as the kernel's timeval
_BUFFER = bytes(_TIMEVAL.size)
MAX_WAIT_S = 1.0  # longer in the socket than this: the real-time clock moved, not the data
TOGETHER_S = 0.0002
"""The reader's clock and the real-time clock count as read at one instant when the reader's
clock, read again after them, has moved at most this: a thread switch between the two reads
(another thread's Python may hold the interpreter for its switch interval, 5 ms) would
otherwise count as time the datagram waited. Read back to back they differ by a microsecond
or two; up to three tries."""
_UNSUPPORTED = {errno.ENOTTY, errno.EINVAL, errno.EOPNOTSUPP, errno.EBADF}
_LINUX = sys.platform.startswith("linux")  # decided once, not on every fix


class ArrivalStamps:
    """The arrival time of the last datagram read from a descriptor, on the reader's clock.

    ``clock`` is the reader's (the link's monotonic clock), ``wall`` the real-time clock the
    kernel stamps with (``time.time``); the two are read back to back (``TOGETHER_S``) when a
    stamp is carried over, not at the read: a reader preempted between its read and the carrying
    over (a busy computer: tens of milliseconds) would otherwise put the arrival that much
    too early. After a refusal that says the descriptor cannot have stamps (not a socket, not
    supported), it stops asking for that descriptor."""

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time) -> None:
        self._clock = clock
        self._wall = wall
        self._refused: int | None = None  # a descriptor that has no stamps
        self.stamped = 0  # arrivals taken from the kernel
        self.unstamped = 0  # arrivals that fell back to the read time

    def enable(self, fd: int | None) -> None:
        """Turn the kernel's stamping on for ``fd`` (a new connection), so that its first
        datagram is stamped too: the first ask does it, and says nothing yet."""
        self._refused = None  # a new connection may be another kind than the last
        if fd is not None and _LINUX:
            try:
                fcntl.ioctl(fd, SIOCGSTAMP, _BUFFER)
            except OSError as exc:
                if exc.errno in _UNSUPPORTED:
                    self._refused = fd

    def arrived(self, fd: int | None, read_at: float) -> float:
        """When the datagram last read from ``fd`` arrived, on the clock that read
        ``read_at`` when it was read; ``read_at`` when the kernel has no stamp for it."""
        if fd is None or fd == self._refused or not _LINUX:
            self.unstamped += 1
            return read_at
        try:
            sec, usec = _TIMEVAL.unpack(fcntl.ioctl(fd, SIOCGSTAMP, _BUFFER))
        except OSError as exc:  # ENOENT: nothing stamped yet (stamping starts now)
            if exc.errno in _UNSUPPORTED:
                self._refused = fd
            self.unstamped += 1
            return read_at
        now, wall = self._now()
        waited = float(wall - (sec + usec * 1e-6))
        arrived = now - waited
        if not 0.0 <= waited <= MAX_WAIT_S:
            self.unstamped += 1
            return read_at
        self.stamped += 1
        return min(arrived, read_at)  # (the two clocks' reads differ by microseconds)

    def _now(self) -> tuple[float, float]:
        """The reader's clock and the real-time clock at one instant (``TOGETHER_S``)."""
        for _ in range(3):
            now = self._clock()
            wall = self._wall()
            if self._clock() - now <= TOGETHER_S:
                break
        return now, wall
