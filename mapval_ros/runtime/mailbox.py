"""The node's frame queue between the subscription callbacks and the validating worker."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any


class Mailbox:
    """A bounded frame queue: ``put`` drops the oldest waiting frame when full (counted), ``take`` waits for one.

    Capacity 1 is pure latest-wins; more rides out slow frames (one waiting for its fix, a GC pause,
    a busy core) without a drop, at the price of that many frames of extra latency while it catches up.
    """

    def __init__(self, capacity: int) -> None:
        self._cond = threading.Condition()
        self._items: deque[Any] = deque()
        self.capacity = capacity
        self._closed = False
        self.dropped = 0

    def put(self, item: Any) -> None:
        with self._cond:
            while len(self._items) >= self.capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cond.notify()

    def take(self, timeout: float) -> Any:
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout)
            return self._items.popleft() if self._items else None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
