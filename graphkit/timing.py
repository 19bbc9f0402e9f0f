"""Per-cell timing: call counts and totals exactly, median and p95 over recent calls.

Recording one call is a list append; memory is bounded (the newest ``KEEP`` samples are
kept for the percentiles), so a robot running for days does not grow.
"""

from __future__ import annotations

import json
import statistics
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KEEP = 10_000


class CellTiming:
    """Durations of one cell's ``process`` calls, in nanoseconds.

    Counts and totals are exact; the newest ``KEEP`` durations sit in a preallocated ring
    of 8-byte integers (80 kB per cell), so memory does not grow with the run.
    """

    __slots__ = ("_ring", "calls", "cell_id", "cell_type", "total_ns")

    def __init__(self, cell_id: str, cell_type: str):
        self.cell_id = cell_id
        self.cell_type = cell_type
        self.calls = 0
        self.total_ns = 0
        self._ring = array("q", bytes(8 * KEEP))

    def record(self, ns: int) -> None:
        self._ring[self.calls % KEEP] = ns
        self.calls += 1
        self.total_ns += ns

    @property
    def samples(self) -> list[int]:
        """The newest durations (at most KEEP), oldest first."""
        n = self.calls
        if n <= KEEP:
            return self._ring[:n].tolist()
        i = n % KEEP
        return (self._ring[i:] + self._ring[:i]).tolist()

    def add_samples(self, samples: list[int]) -> None:
        """Add durations recorded elsewhere (another process or thread)."""
        for ns in samples:
            self.record(ns)

    def summary(self, frame_total_ns: int) -> dict[str, Any]:
        recent = self.samples
        ms = 1e-6
        p95 = (statistics.quantiles(recent, n=20, method="inclusive")[18]
               if len(recent) >= 2 else (recent[0] if recent else 0))
        return {
            "cell": self.cell_id,
            "type": self.cell_type,
            "calls": self.calls,
            "total_ms": self.total_ns * ms,
            "mean_ms": (self.total_ns / self.calls * ms) if self.calls else 0.0,
            "median_ms": statistics.median(recent) * ms if recent else 0.0,
            "p95_ms": p95 * ms,
            "share": self.total_ns / frame_total_ns if frame_total_ns else 0.0,
        }


class LiveStats:
    """What a live run's sources saw: messages received, dropped oldest-first (the graph
    fell behind) and lost on the way before they arrived, and each frame's end-to-end
    latency, from when its data was
    produced (the publisher's timestamp) to the end of its iteration. Thread-safe
    counters; latencies in a bounded ring like the cell timings."""

    def __init__(self) -> None:
        self.received = 0
        self.dropped = 0
        self.lost = 0
        self.latency = CellTiming("latency", "live")

    @property
    def active(self) -> bool:
        return self.received > 0 or self.latency.calls > 0

    def count(self, received: int, dropped: int, lost: int = 0) -> None:
        """Set the totals a source counted so far."""
        self.received, self.dropped, self.lost = received, dropped, lost

    def as_dict(self) -> dict[str, Any]:
        recent = self.latency.samples
        p95 = (statistics.quantiles(recent, n=20, method="inclusive")[18]
               if len(recent) >= 2 else (recent[0] if recent else 0))
        return {"received": self.received, "dropped": self.dropped, "lost": self.lost,
                "drop_rate": self.dropped / self.received if self.received else 0.0,
                "latency_median_ms": statistics.median(recent) * 1e-6 if recent else 0.0,
                "latency_p95_ms": p95 * 1e-6}

    def line(self) -> str:
        d = self.as_dict()
        lost = f", {d['lost']} lost on the way" if d["lost"] else ""
        return (f"live: {d['received']} frame(s) received, {d['dropped']} dropped "
                f"({100 * d['drop_rate']:.1f} %){lost}, end-to-end latency median "
                f"{d['latency_median_ms']:.1f} ms, p95 {d['latency_p95_ms']:.1f} ms")


@dataclass
class RunStats:
    """Timings of a whole run: one :class:`CellTiming` per cell plus frame wall times."""

    cells: dict[str, CellTiming] = field(default_factory=dict)
    frame_timing: CellTiming = field(default_factory=lambda: CellTiming("frame", "frame"))
    live: LiveStats | None = None  # set by a run whose sources were live

    @property
    def frames(self) -> int:
        return self.frame_timing.calls

    @property
    def frames_total_ns(self) -> int:
        return self.frame_timing.total_ns

    def record_frame(self, ns: int) -> None:
        self.frame_timing.record(ns)

    def as_dict(self) -> dict[str, Any]:
        recent = self.frame_timing.samples
        out = {
            "frames": self.frames,
            "frame_total_ms": self.frames_total_ns * 1e-6,
            "frame_median_ms": statistics.median(recent) * 1e-6 if recent else 0.0,
            "cells": [c.summary(self.frames_total_ns) for c in self.cells.values()],
        }
        if self.live is not None:
            out["live"] = self.live.as_dict()
        return out

    def write_json(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write the stats as JSON atomically (temporary file, then rename)."""
        from graphkit.atomic import atomic_write_text
        data = self.as_dict()
        if extra:
            data.update(extra)
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")

    def table_rows(self) -> list[tuple[str, ...]]:
        rows = []
        for s in sorted((c.summary(self.frames_total_ns) for c in self.cells.values()),
                        key=lambda r: -r["total_ms"]):
            rows.append((s["cell"], s["type"], str(s["calls"]), f"{s['total_ms']:.2f}",
                         f"{s['mean_ms']:.3f}", f"{s['median_ms']:.3f}",
                         f"{s['p95_ms']:.3f}", f"{100 * s['share']:.1f}%"))
        return rows

    TABLE_HEADER = ("cell", "type", "calls", "total ms", "mean ms", "median ms", "p95 ms",
                    "share")
