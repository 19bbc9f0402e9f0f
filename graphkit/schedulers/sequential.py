"""The sequential scheduler: one iteration after another, cells in topological order.

Deterministic, so it is the reference the other schedulers are tested against. Per-cell
timing is on by default and costs two clock reads per call.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from graphkit.cell import Cell, EndOfStream, Interrupted, RunContext, SkipIteration
from graphkit.errors import CellFailure, GraphkitError
from graphkit.graph import Graph
from graphkit.schedulers.plan import (
    ABSENT,
    Plan,
    Step,
    compile_plan,
    start_steps,
    stop_steps,
    summarize_value,
)
from graphkit.timing import RunStats

OK, SKIPPED, ENDED, INTERRUPTED = "ok", "skipped", "ended", "interrupted"


@dataclass
class RunResult:
    """What a run did.

    ``stopped_by`` is ``"end-of-stream"``, ``"frames"`` (the ``frames`` limit),
    ``"interrupt"`` (Ctrl-C) or ``"error"``.
    """

    iterations: int = 0
    skipped: int = 0
    stopped_by: str = "frames"
    failures: list[CellFailure] = field(default_factory=list)
    stats: RunStats = field(default_factory=RunStats)
    collected: dict[str, list[Any]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.stopped_by != "error"


class StopFlag:
    """Set from a signal handler; checked between cells so a run stops after the current one."""

    def __init__(self) -> None:
        self.requested = False


class SequentialScheduler:
    """Run a graph frame by frame in one thread.

    Parameters
    ----------
    timing : record per-cell durations (default on).
    on_error : ``"stop"`` ends the run at the first failing cell; ``"skip"`` drops that
        frame, records the failure and goes on.
    observers : objects with ``wrap(step)``, given each plan step to wrap its ``process``
        (a :class:`~graphkit.trace.Tracer`, a :class:`~graphkit.taps.TapRecorder`).
    """

    name = "sequential"

    def __init__(self, timing: bool = True, on_error: str = "stop",
                 observers: Iterable[Any] = ()):
        if on_error not in ("stop", "skip"):
            raise GraphkitError(f"on_error must be 'stop' or 'skip'; got {on_error!r}")
        self.timing = timing
        self.on_error = on_error
        self.observers = tuple(observers)

    def run(self, graph: Graph, *, frames: int | None = None,
            context: RunContext | None = None, collect: Iterable[str] = (),
            cells: Mapping[str, Cell] | None = None,
            on_frame: Callable[[int], None] | None = None,
            handle_sigint: bool = False) -> RunResult:
        """Run until a source ends, ``frames`` iterations have run, or Ctrl-C.

        ``collect`` names outputs (``"cell.port"``) whose value is kept for every
        iteration in ``result.collected`` (absent values as :data:`ABSENT`).
        Raises :class:`CellFailure` when a cell fails and ``on_error="stop"``; the result
        so far is attached as ``err.result``.
        """
        result = RunResult()
        try:
            plan = compile_plan(graph, cells)
        except CellFailure as err:
            result.stopped_by = "error"
            result.failures.append(err)
            err.result = result  # type: ignore[attr-defined]
            raise
        result.stats.cells = {s.node_id: s.timing for s in plan.steps}
        for observer in self.observers:
            for step in plan.steps:
                observer.wrap(step)
        collect_slots = [(name, plan.slot_of[tuple(name.split(".", 1))]) for name in collect]
        for name, _ in collect_slots:
            result.collected[name] = []
        context = context or RunContext(".", graph.name)
        flag = StopFlag()
        context.attach_stop_flag(flag)
        restore = install_sigint(flag) if handle_sigint else None
        started: list[Step] = []
        try:
            start_steps(plan.steps, context, started)
            self._loop(plan, frames, result, collect_slots, flag, on_frame, context)
        except CellFailure as err:
            result.stopped_by = "error"
            result.failures.append(err)
            err.result = result  # type: ignore[attr-defined]
            stop_steps(started, result)
            raise
        finally:
            if restore is not None:
                restore()
            result.warnings = context.warning_lines()
            if context.live_stats.active:
                result.stats.live = context.live_stats
        stop_steps(started, result)
        return result

    def _loop(self, plan: Plan, frames: int | None, result: RunResult,
              collect_slots: list[tuple[str, int]], flag: StopFlag,
              on_frame: Callable[[int], None] | None, context: RunContext) -> None:
        slots: list[Any] = [ABSENT] * plan.n_slots
        steps = plan.steps
        stats = result.stats
        timing = self.timing
        clock = time.perf_counter_ns
        frame = 0
        live = context.live_stats
        while frames is None or frame < frames:
            context.frame = frame
            context.frame_origin_ns = None
            t0 = clock()
            status = run_iteration(steps, slots, frame, flag, timing)
            origin = context.frame_origin_ns
            if origin is not None and status is OK:
                live.latency.record(time.time_ns() - origin)
            if isinstance(status, CellFailure):
                if self.on_error == "stop":
                    raise status
                result.failures.append(status)
                status = SKIPPED
            if status is ENDED:
                result.stopped_by = "end-of-stream"
                return
            if status is INTERRUPTED:
                result.stopped_by = "interrupt"
                return
            stats.record_frame(clock() - t0)
            result.iterations += 1
            if status is SKIPPED:
                result.skipped += 1
            for name, idx in collect_slots:
                result.collected[name].append(ABSENT if status is SKIPPED else slots[idx])
            if on_frame is not None:
                on_frame(frame)
            frame += 1
        result.stopped_by = "frames"


def run_iteration(steps: list[Step], slots: list[Any], frame: int, flag: StopFlag,
                  timing: bool = True) -> str | CellFailure:
    """Run every step once. Returns OK, SKIPPED, ENDED, INTERRUPTED, or the failure."""
    clock = time.perf_counter_ns
    absent = ABSENT
    for step in steps:
        if flag.requested:
            return INTERRUPTED
        kwargs = {}
        missing = False
        for name, idx, required, default in step.bindings:
            value = slots[idx] if idx >= 0 else absent
            if value is absent:
                if required:
                    missing = True
                    break
                value = default
            kwargs[name] = value
        if missing:
            for _, idx in step.outs:
                slots[idx] = absent
            continue
        t0 = clock() if timing else 0
        try:
            out = step.process(**kwargs)
        except SkipIteration:
            if timing:
                step.timing.record(clock() - t0)
            return SKIPPED
        except EndOfStream:
            if timing:
                step.timing.record(clock() - t0)
            return ENDED
        except Interrupted:
            return INTERRUPTED
        except Exception as err:
            if timing:
                step.timing.record(clock() - t0)
            return cell_failure(step, frame, kwargs, err)
        if timing:
            step.timing.record(clock() - t0)
        if step.outs:
            if type(out) is not dict and not isinstance(out, Mapping):
                return cell_failure(step, frame, kwargs, TypeError(
                    f"process returned {type(out).__name__}, not a dict of outputs "
                    f"{[n for n, _ in step.outs]}"))
            found = 0
            for name, idx in step.outs:
                value = out.get(name, absent)
                if value is not absent:
                    found += 1
                slots[idx] = value
            if found != len(out):
                unknown = sorted(set(out) - {n for n, _ in step.outs})
                return cell_failure(step, frame, kwargs, KeyError(
                    f"process returned unknown output(s) {unknown}; declared outputs are "
                    f"{[n for n, _ in step.outs]}"))
    return OK


def cell_failure(step: Step, frame: int, kwargs: dict[str, Any], err: Exception) -> CellFailure:
    summary = ", ".join(f"{k}={summarize_value(v)}" for k, v in kwargs.items())
    failure = CellFailure(step.node_id, type(step.cell).name, frame, "process", summary, err)
    failure.__cause__ = err
    return failure


def install_sigint(flag: StopFlag) -> Callable[[], None] | None:
    """First Ctrl-C: stop after the current cell. Second: interrupt at once."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        if flag.requested:
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        flag.requested = True

    signal.signal(signal.SIGINT, handler)
    return lambda: signal.signal(signal.SIGINT, previous)
