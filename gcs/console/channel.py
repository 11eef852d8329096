"""A bounded, latest-value hand-over between two threads: the writer never waits.

The mission loop ``put``\\ s what the console should show; the console's event loop
``take``\\ s the newest value when it is ready for one. A value not taken before the next
``put`` is replaced (and counted in :attr:`LatestValue.replaced`): a slow reader drops
frames, the writer never blocks on it and no queue grows.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestValue(Generic[T]):
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value: T | None = None
        self._version = 0
        self._taken = 0
        self.replaced = 0

    def put(self, value: T) -> None:
        with self._lock:
            if self._version != self._taken:
                self.replaced += 1
            self._value = value
            self._version += 1

    def take(self) -> T | None:
        """The newest value if it was not taken yet, else None."""
        with self._lock:
            if self._version == self._taken:
                return None
            self._taken = self._version
            return self._value

    def peek(self) -> T | None:
        """The newest value, taken or not."""
        with self._lock:
            return self._value

    @property
    def version(self) -> int:
        return self._version
