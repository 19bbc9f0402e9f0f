"""A recorded or simulated source fed as a live sensor (``graphkit run --live``): a thread
reads frames at their recorded pace (or the source's rate) into a drop-oldest buffer, so
a graph slower than the sensor sees the newest frames and the rest are dropped and
counted, as they would be on a robot."""

from __future__ import annotations

import threading
import time

from cells.buffers import DropOldest
from cells.sources.base import FrameSource, Sample
from graphkit import Interrupted

POLL_S = 0.05


class LiveFeed(FrameSource):
    """Wraps a backend: ``read`` returns the oldest waiting frame, not frame ``index``."""

    live = True

    def __init__(self, backend: FrameSource, rate: float, depth: int = 1,
                 loop: bool = False, stop_requested=lambda: False):
        self.backend, self.rate, self.loop = backend, rate, loop
        self.buffer = DropOldest(depth)
        self.stop_requested = stop_requested
        self._done = threading.Event()
        self._ended = False
        self._error: Exception | None = None
        self._thread: threading.Thread | None = None
        self.origin_ns: int | None = None

    def open(self) -> None:
        self.backend.open()
        self._thread = threading.Thread(target=self._produce, name="live-feed",
                                        daemon=True)
        self._thread.start()

    def _produce(self) -> None:
        t0 = time.monotonic()
        first: float | None = None
        i = emitted = 0
        try:
            while not self._done.is_set():
                n = self.backend.count()
                if n is not None and i >= n:
                    if not self.loop or n == 0:
                        break
                    i = 0
                try:
                    sample = self.backend.read(i)
                except IndexError:
                    break
                i += 1
                stamp = sample.timestamp
                if first is None and stamp is not None:
                    first = stamp
                due = (t0 + (stamp - first) if stamp is not None and first is not None
                       and stamp >= first else t0 + emitted / self.rate)
                wait = due - time.monotonic()
                if wait > 0 and self._done.wait(wait):
                    break
                emitted += 1
                self.buffer.put((time.time_ns(), sample))
        except Exception as err:  # handed to the reader, which fails with it
            self._error = err
        finally:
            self._ended = True

    def count(self) -> int | None:
        return None

    def counts(self) -> tuple[int, int]:
        return self.buffer.received, self.buffer.dropped

    def read(self, index: int) -> Sample:
        while True:
            if self.stop_requested():
                raise Interrupted
            item = self.buffer.get(POLL_S)
            if item is not None:
                self.origin_ns, sample = item
                return sample
            if self._ended and not self.buffer.items:
                if self._error is not None:
                    raise self._error
                raise IndexError(index)

    def close(self) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.backend.close()
