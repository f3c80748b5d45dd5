"""A one-slot, drop-oldest hand-over between a subscription callback and a slow worker, or between two
worker stages (no ROS)."""
from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """Holds only the newest item; ``put`` replaces (and counts) an item nobody took yet."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._closed = False
        self.dropped = 0
        self.received = 0

    def put(self, item: T) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self.received += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> T | None:
        """The newest item, waiting up to ``timeout`` s; None on time-out or after close()."""
        with self._cond:
            if self._item is None and not self._closed:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            if item is not None:
                self._cond.notify_all()  # a producer may wait in wait_empty
            return item

    def wait_empty(self, timeout: float | None = None) -> bool:
        """Wait until the slot holds nothing (the consumer took the last item) or it closes, up to
        ``timeout`` s; whether it is empty. A producer whose work is wasted when its item is replaced
        unread (decoding a frame that the network never sees) waits here first."""
        with self._cond:
            if self._item is not None and not self._closed:
                self._cond.wait_for(lambda: self._item is None or self._closed, timeout)
            return self._item is None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed
