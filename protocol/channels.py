"""Thread-safe hand-over from Zenoh's receive threads to the code that uses the messages.

Zenoh runs subscriber callbacks on its own threads; the callback validates the message
(:mod:`protocol.receive`) and puts it into one of these, then returns. The consumer (a
50 Hz control loop, a status table) reads when it wants:

- :class:`LatestValue`: only the newest value (the target estimate, the plan).
- :class:`LatestByKey`: the newest value per key (every neighbour's state).
- :class:`BoundedQueue`: every value in order, the oldest dropped and counted when full
  (commands, acknowledgements, liveliness events: each must be seen).

Validation happens before the hand-over, so a flood of garbage never pushes a valid
value out of a channel.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestValue(Generic[T]):
    """Holds the newest value put; ``version`` counts the puts."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._version = 0

    def put(self, value: T) -> None:
        with self._cond:
            self._value = value
            self._version += 1
            self._cond.notify_all()

    def get(self) -> T | None:
        with self._cond:
            return self._value

    def take(self) -> T | None:
        """The newest value, and forget it (``None`` until the next put)."""
        with self._cond:
            value, self._value = self._value, None
            return value

    @property
    def version(self) -> int:
        with self._cond:
            return self._version

    def wait(self, timeout: float, newer_than: int = 0) -> T | None:
        """Block until a put numbered above ``newer_than`` (or ``timeout`` s); the value."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._version <= newer_than:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._value


class LatestByKey(Generic[T]):
    """The newest value per key."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, T] = {}

    def put(self, key: str, value: T) -> None:
        with self._lock:
            self._values[key] = value

    def get(self, key: str) -> T | None:
        with self._lock:
            return self._values.get(key)

    def snapshot(self) -> dict[str, T]:
        """A copy of every key's newest value."""
        with self._lock:
            return dict(self._values)

    def discard(self, key: str) -> None:
        with self._lock:
            self._values.pop(key, None)


class BoundedQueue(Generic[T]):
    """A FIFO of at most ``capacity`` items; a put on a full queue drops the oldest."""

    def __init__(self, capacity: int = 256) -> None:
        if capacity < 1:
            raise ValueError(f"capacity {capacity} must be >= 1")
        self._cond = threading.Condition()
        self._items: deque[T] = deque(maxlen=capacity)
        self.overflowed = 0
        """Items dropped because the queue was full."""

    def put(self, item: T) -> None:
        with self._cond:
            if len(self._items) == self._items.maxlen:
                self.overflowed += 1
            self._items.append(item)
            self._cond.notify_all()

    def get(self, timeout: float = 0.0) -> T | None:
        """The oldest item, waiting up to ``timeout`` s for one; ``None`` if there is none."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._items:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._items.popleft()

    def drain(self) -> list[T]:
        """Every item now queued, oldest first."""
        with self._cond:
            items = list(self._items)
            self._items.clear()
            return items

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)
