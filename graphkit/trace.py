"""Trace export: one span per cell call, in the Chrome trace event format.

The file opens in Perfetto (ui.perfetto.dev) or chrome://tracing: one row per thread,
a span per ``process`` call named after the cell with its frame, and — under the
threaded scheduler — the time each call waited in the ready queue for a free thread.
Events are kept in memory (at most ``limit``; later ones are counted, not kept).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any

from graphkit.atomic import atomic_write_text


class Tracer:
    """Collects trace events; ``wrap(step)`` makes a plan step record its calls."""

    def __init__(self, limit: int = 1_000_000):
        self.events: list[dict[str, Any]] = []
        self.limit = limit
        self.lost = 0
        self._t0 = time.perf_counter_ns()
        self._pid = os.getpid()
        self._threads: dict[int, str] = {}

    def _add(self, event: dict[str, Any]) -> None:
        if len(self.events) < self.limit:
            self.events.append(event)
        else:
            self.lost += 1

    def _tid(self) -> int:
        tid = threading.get_ident()
        if tid not in self._threads:
            self._threads[tid] = threading.current_thread().name
        return tid

    def span(self, name: str, cat: str, start_ns: int, end_ns: int,
             args: dict[str, Any]) -> None:
        self._add({"name": name, "cat": cat, "ph": "X", "pid": self._pid,
                   "tid": self._tid(), "ts": (start_ns - self._t0) / 1000,
                   "dur": (end_ns - start_ns) / 1000, "args": args})

    def wait_span(self, cell_id: str, frame: int, queued_ns: int, started_ns: int) -> None:
        """Time a ready call waited for a thread (shown on the thread that then ran it)."""
        self.span(f"wait {cell_id}", "queue", queued_ns, started_ns, {"frame": frame})

    def wrap(self, step: Any) -> None:
        """Replace ``step.process`` by a version that records a span per call."""
        process, cell_id, cell = step.process, step.node_id, step.cell
        clock = time.perf_counter_ns
        cell_type = type(cell).name

        def traced(**kwargs: Any) -> Any:
            t0 = clock()
            try:
                return process(**kwargs)
            finally:
                frame = cell.context.frame if cell.context is not None else -1
                self.span(cell_id, "cell", t0, clock(), {"frame": frame, "type": cell_type})

        step.process = traced

    def as_dict(self) -> dict[str, Any]:
        meta = [{"name": "thread_name", "ph": "M", "pid": self._pid, "tid": tid,
                 "args": {"name": name}} for tid, name in self._threads.items()]
        return {"traceEvents": meta + self.events, "displayTimeUnit": "ms",
                "otherData": {"lost_events": self.lost}}

    def write(self, path: str | Path) -> Path:
        atomic_write_text(path, json.dumps(self.as_dict()))
        return Path(path)
