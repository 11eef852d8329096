"""When the autopilot took a message, on our clock: its boot-time stamp mapped (pure).

A fix's ``time_boot_ms`` is when the autopilot's estimator had that position; the moment our
reading thread sees it is later by the link's latency and whatever delayed the thread (a
loaded computer: tens of milliseconds). Where the fix is used for what it says at an instant
(the pose a camera had at its exposure), the receive time is the wrong stamp: at 0.6 m/s a
20 ms delay is 1.2 cm, more than the whole target estimate's error. The offset between the
two clocks is estimated the usual way (PX4's and NTP's): the smallest ``received - boot``
over a sliding window of recent messages, which is the true offset plus the smallest latency
seen (sub-millisecond on a wired or loopback link). ``received`` is the datagram's arrival
where the kernel stamps it (a UDP link, :mod:`companion.link.arrival`), so that a loop that
reads late does not add its wait; else the read. The window follows a slow drift between
the clocks; a boot time that goes back (the autopilot rebooted) starts afresh.
"""

from __future__ import annotations

from collections import deque


class BootClock:
    """Maps an autopilot's boot-time stamps to the receiver's monotonic clock."""

    def __init__(self, window: int = 250) -> None:
        self._window = window
        self._offsets: deque[tuple[int, float]] = deque()  # (index, offset), increasing
        self._n = 0
        self._last_boot = -1.0

    def taken_at(self, boot_s: float, received_at: float) -> float:
        """When a message stamped ``boot_s`` (autopilot seconds since boot) that arrived at
        ``received_at`` (our monotonic seconds) was taken, on our clock; never after its
        arrival."""
        if boot_s < self._last_boot:
            self._offsets.clear()  # the autopilot rebooted: its clock started again
        self._last_boot = boot_s
        offset = received_at - boot_s
        while self._offsets and self._offsets[-1][1] >= offset:
            self._offsets.pop()  # a larger offset can never be the window's minimum again
        self._offsets.append((self._n, offset))
        while self._offsets[0][0] <= self._n - self._window:
            self._offsets.popleft()
        self._n += 1
        return min(received_at, boot_s + self._offsets[0][1])
