"""Mission time: the router's clock, as each computer measures it (issue 12).

Every stamp on the wire (an envelope's ``header.stamp``, a state's or an estimate's
``stamp``) is compared with the receiver's clock by the receive rules and by the control
and tracking code. Two computers whose clocks disagree by 2 s drop each other's every
message (measured: the ground dropped all 265 of a companion's states and statuses as
"future", the companion all 119 target estimates and every plan as "stale", in 6 s).

The fix is a single, enforced time source: the Zenoh router stamps every sample that passes
through it with its hybrid logical clock (a client's samples carry no stamp of their own;
the router's ``timestamping`` is on by default). Each process measures its offset to that
clock from the samples it receives::

    offset = min over the last window_s of (local receive time - router stamp)

which is its clock's offset plus the smallest one-hop delay (sub-millisecond on a LAN, a
few ms over Wi-Fi), and keeps *mission time* ``local clock - offset``. Every stamp a
process writes and every age it judges is in mission time, so clocks that disagree by
seconds agree on the wire. A clock step shows at once when it is forward (a smaller
difference); a backward step shows once the older minimum leaves the window.

Without a router (peers only) samples carry no stamp: the offset stays 0 and the local
clock is mission time, as before (then the computers' clocks must agree: NTP or GNSS).
Pure of Zenoh: :meth:`MissionClock.observe` takes the stamp as seconds.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

Clock = Callable[[], float]

class MissionClock:
    """This computer's estimate of the router's clock; thread-safe; call it for the time."""

    def __init__(self, local: Clock = time.time, window_s: float = 10.0,
                 max_offset_s: float = 3600.0) -> None:
        self._local = local
        self.window_s = window_s
        self.max_offset_s = max_offset_s
        self._lock = threading.Lock()
        self._mins: deque[tuple[float, float]] = deque()  # (local time, difference), rising
        self._offset = 0.0
        self.samples = 0
        self.refused = 0  # stamps further off than max_offset_s (nonsense, not a clock)

    def __call__(self) -> float:
        return self._local() - self._offset

    @property
    def offset_s(self) -> float:
        """Local clock minus mission time (plus the smallest delay), seconds; 0 until a
        stamped sample arrived."""
        return self._offset

    @property
    def calibrated(self) -> bool:
        return self.samples > 0

    def observe(self, stamp: float) -> None:
        """A sample stamped ``stamp`` (the router's clock, UNIX s) arrived just now."""
        t = self._local()
        diff = t - stamp
        if not -self.max_offset_s <= diff <= self.max_offset_s:
            self.refused += 1
            return
        with self._lock:
            mins = self._mins
            while mins and mins[-1][1] >= diff:
                mins.pop()
            mins.append((t, diff))
            horizon = t - self.window_s
            while mins[0][0] < horizon:
                mins.popleft()
            self._offset = mins[0][1]
            self.samples += 1
