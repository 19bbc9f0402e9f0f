"""A bounded buffer between a producer thread (a sensor, a subscription) and the graph."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any


class DropOldest:
    """A bounded buffer: when full, a new item pushes out the oldest (counted)."""

    def __init__(self, depth: int):
        self.items: deque[Any] = deque(maxlen=depth)
        self.cond = threading.Condition()
        self.received = 0
        self.dropped = 0

    def put(self, item: Any) -> None:
        with self.cond:
            if len(self.items) == self.items.maxlen:
                self.dropped += 1
            self.items.append(item)
            self.received += 1
            self.cond.notify_all()

    def get(self, timeout: float) -> Any | None:
        """The oldest item, waiting up to ``timeout`` s; None when none came."""
        with self.cond:
            if not self.items:
                self.cond.wait(timeout)
            return self.items.popleft() if self.items else None

    def newest(self) -> Any | None:
        with self.cond:
            return self.items[-1] if self.items else None

    def snapshot(self) -> list[Any]:
        with self.cond:
            return list(self.items)
