"""The threaded scheduler: independent branches run at once and frames are pipelined.

Each cell is an actor that handles its frames one at a time, in order (cells keep state),
while a pool of threads runs whichever cells have a complete frame waiting: a cell works
on frame *f + 1* while the next one down still works on *f*, and the two sides of a
diamond run side by side. Work that releases the GIL (numpy, Open3D, I/O) then uses
several cores.

Every connection is a bounded queue of frames (``queue_size``, default 4) with a policy:
``block`` (the producer waits for room; nothing is lost) or ``drop-oldest`` (the oldest
waiting frame is dropped for that consumer and everything downstream of it — for live
viewers that must not slow the robot down). Frames travel as tokens: a value, ABSENT, or
SKIP for a frame that was skipped upstream, so every cell sees every frame exactly once
and outputs equal the sequential scheduler's. One difference: ``SkipIteration`` drops
the frame for the cells downstream of the one that raised it; cells on independent
branches have already run (in the sequential scheduler, cells later in topological order
do not). Sources run together as one stage, in graph order, as in the sequential loop.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from graphkit.cell import Cell, RunContext
from graphkit.errors import CellFailure, GraphkitError
from graphkit.graph import Graph
from graphkit.schedulers.plan import ABSENT, Step, compile_plan, start_steps, stop_steps
from graphkit.schedulers.sequential import (
    ENDED,
    INTERRUPTED,
    SKIPPED,
    RunResult,
    StopFlag,
    install_sigint,
    run_iteration,
)

POLICIES = ("block", "drop-oldest")


class _Skip:
    __slots__ = ()

    def __repr__(self) -> str:
        return "SKIP"


SKIP: Any = _Skip()  # the token of a frame skipped (or dropped) upstream


@dataclass(eq=False)
class _Edge:
    consumer: _Actor
    port: str
    capacity: int
    policy: str


@dataclass(eq=False)
class _Actor:
    """One cell (or the group of all sources) with its private slots and inbox."""

    name: str
    steps: list[Step]  # private Steps whose slot indices point into ``slots``
    slots: list[Any]
    in_ports: list[str]  # connected inputs, by "port" name of the local binding
    in_slot: dict[str, int]
    out_slot: dict[str, int]  # "port" (or "cell.port" for the source group) -> slot
    out_edges: dict[str, list[_Edge]] = field(default_factory=dict)
    producers: list[_Actor] = field(default_factory=list)
    pending: dict[int, dict[str, Any]] = field(default_factory=dict)
    count: dict[str, int] = field(default_factory=dict)  # frames waiting per input port
    dropped: set[int] = field(default_factory=set)
    next_frame: int = 0
    running: bool = False
    done: bool = False
    source: bool = False


class ThreadedScheduler:
    """Run a graph with a pool of ``threads`` (default: one per core), pipelined.

    Parameters
    ----------
    queue_size : frames a connection holds before its policy applies (≥ 1).
    policies : per connection, by destination input ``"cell.port"``: ``"block"``
        (default) or ``"drop-oldest"``.
    on_error : ``"stop"`` ends the run at the first failing cell (frames already being
        worked on finish); ``"skip"`` drops that frame, records the failure, goes on.
    observers : objects with ``wrap(step)`` (see the sequential scheduler); a
        :class:`~graphkit.trace.Tracer` also receives the time each call waited in the
        ready queue.
    """

    name = "threaded"

    def __init__(self, threads: int | None = None, queue_size: int = 4,
                 policies: Mapping[str, str] | None = None, on_error: str = "stop",
                 timing: bool = True, observers: Iterable[Any] = ()):
        if on_error not in ("stop", "skip"):
            raise GraphkitError(f"on_error must be 'stop' or 'skip'; got {on_error!r}")
        if queue_size < 1:
            raise GraphkitError(f"queue_size must be >= 1; got {queue_size}")
        for target, policy in (policies or {}).items():
            if policy not in POLICIES:
                raise GraphkitError(f"queue policy of '{target}' must be one of "
                                    f"{', '.join(POLICIES)}; got {policy!r}")
        self.threads = threads or os.cpu_count() or 1
        self.queue_size, self.policies = queue_size, dict(policies or {})
        self.on_error, self.timing = on_error, timing
        self.observers = tuple(observers)
        self.tracer = next((o for o in self.observers if hasattr(o, "wait_span")), None)

    # -- set-up -----------------------------------------------------------------------------
    def check(self, graph: Graph) -> None:
        """Raise GraphkitError when a queue policy names no connection of ``graph``."""
        ends = {f"{e.dst}.{e.dst_port}" for e in graph.edges}
        unknown = [t for t in self.policies if t not in ends]
        if unknown:
            from graphkit.errors import did_you_mean
            raise GraphkitError(f"queue policy for {unknown[0]!r}: no connection ends at "
                                f"that input{did_you_mean(unknown[0], sorted(ends))} "
                                "(give the consumer's cell.port)")

    def _actors(self, graph: Graph, plan: Any) -> tuple[_Actor, list[_Actor]]:
        self.check(graph)
        feeding = {(e.dst, e.dst_port): (e.src, e.src_port) for e in graph.edges}
        # cells with no connected input run with the sources, once per frame, in order
        source_steps = [s for s in plan.steps if all(b[1] < 0 for b in s.bindings)]
        src = _private(source_steps, True, "sources")
        actors, by_cell = [src], {s.node_id: src for s in source_steps}
        for step in plan.steps:
            if step.node_id not in by_cell:
                actor = _private([step], False, step.node_id)
                actors.append(actor)
                by_cell[step.node_id] = actor
        self._by_cell = by_cell
        for actor in actors[1:]:
            step = actor.steps[0]
            for port in actor.in_ports:
                src_id, src_port = feeding[(step.node_id, port)]
                producer = by_cell[src_id]
                key = f"{src_id}.{src_port}" if producer.source else src_port
                edge = _Edge(actor, port, self.queue_size,
                             self.policies.get(f"{step.node_id}.{port}", "block"))
                producer.out_edges.setdefault(key, []).append(edge)
                if producer not in actor.producers:
                    actor.producers.append(producer)
                actor.count[port] = 0
        return src, actors

    # -- the run ------------------------------------------------------------------------------
    def run(self, graph: Graph, *, frames: int | None = None,
            context: RunContext | None = None, collect: Iterable[str] = (),
            cells: Mapping[str, Cell] | None = None,
            on_frame: Callable[[int], None] | None = None,
            handle_sigint: bool = False) -> RunResult:
        result = RunResult()
        plan = compile_plan(graph, cells)
        result.stats.cells = {s.node_id: s.timing for s in plan.steps}
        context = context or RunContext(".", graph.name)
        for observer in self.observers:
            for step in plan.steps:
                observer.wrap(step)
        src, actors = self._actors(graph, plan)
        run = _Run(self, src, actors, self._by_cell, frames, collect, result, on_frame,
                   context)
        flag = StopFlag()
        run.flag = flag
        context.attach_stop_flag(flag)
        restore = install_sigint(flag) if handle_sigint else None
        started: list[Step] = []
        try:
            start_steps(plan.steps, context, started)
            run.go()
            if run.failure is not None:
                raise run.failure
        except CellFailure as err:
            result.stopped_by = "error"
            if err not in result.failures:
                result.failures.append(err)
            err.result = result  # type: ignore[attr-defined]
            stop_steps(started, result)
            raise
        finally:
            if restore is not None:
                restore()
            result.warnings = context.warning_lines() + run.drop_warnings()
            run.finish_collected()
        stop_steps(started, result)
        return result


def _private(steps: list[Step], group: bool, name: str) -> _Actor:
    """An actor running copies of ``steps`` on a small private slot list. The source
    ``group`` names its outputs "cell.port"; a single cell's are named "port"."""
    slots_of: dict[Any, int] = {}
    in_ports, in_slot, out_slot, private = [], {}, {}, []
    for step in steps:
        bindings = []
        for port, idx, required, default in step.bindings:
            local = -1
            if idx >= 0:
                local = slots_of.setdefault(("in", port), len(slots_of))
                in_ports.append(port)
                in_slot[port] = local
            bindings.append((port, local, required, default))
        outs = []
        for port, _ in step.outs:
            local = slots_of.setdefault(("out", step.node_id, port), len(slots_of))
            out_slot[f"{step.node_id}.{port}" if group else port] = local
            outs.append((port, local))
        copy = Step(step.node_id, step.cell, tuple(bindings), tuple(outs), step.timing)
        copy.process = step.process  # the traced one when a tracer wrapped it
        private.append(copy)
    return _Actor(name, private, [ABSENT] * len(slots_of), in_ports, in_slot, out_slot,
                  source=group)


class _Run:
    """The state of one run, guarded by one lock; pool threads execute ready actors."""

    def __init__(self, sched: ThreadedScheduler, src: _Actor, actors: list[_Actor],
                 by_cell: dict[str, _Actor], frames: int | None, collect: Iterable[str],
                 result: RunResult, on_frame: Callable[[int], None] | None,
                 context: RunContext):
        self.sched, self.src, self.actors, self.result = sched, src, actors, result
        self.context = context
        self.lock = threading.Condition()
        self.work: queue.SimpleQueue = queue.SimpleQueue()
        self.end = frames if frames is not None else None  # first frame not run
        self.limit_reached_by = "frames"
        self.running = 0
        self.n_done = 0
        self.failure: CellFailure | None = None
        self.flag = StopFlag()
        self.on_frame = on_frame
        self.collect = list(collect)
        self.collected: dict[int, dict[str, Any]] = {}
        self.skipped: set[int] = set()
        self.frame_left: dict[int, int] = {}
        self.frame_start: dict[int, int] = {}
        self.drops: dict[str, int] = {}
        self.collect_at: dict[str, list[str]] = {}  # actor name -> collected names
        for name in self.collect:
            owner = by_cell[name.split(".", 1)[0]]
            self.collect_at.setdefault(owner.name, []).append(name)

    # all methods ending in _locked are called with self.lock held
    def go(self) -> None:
        threads = [threading.Thread(target=self._worker, daemon=True,
                                    name=f"graphkit-{i}") for i in range(self.sched.threads)]
        for t in threads:
            t.start()
        with self.lock:
            self._try_locked([self.src])
            while not self._finished_locked():
                self.lock.wait(0.1)  # wake up now and then so Ctrl-C is handled
                if self.flag.requested and self.end is None:
                    self.end = self.src.next_frame + (1 if self.src.running else 0)
                    self.limit_reached_by = "interrupt"
                    self._try_locked(self.actors)
        for _ in threads:
            self.work.put(None)
        for t in threads:
            t.join()
        r = self.result
        r.iterations = self.end if self.end is not None else 0
        r.stopped_by = "error" if self.failure is not None else self.limit_reached_by
        r.skipped = len([f for f in self.skipped if self.end is None or f < self.end])

    def _finished_locked(self) -> bool:
        return self.n_done == len(self.actors) and self.running == 0

    def _worker(self) -> None:
        clock = time.perf_counter_ns
        tracer = self.sched.tracer
        while True:
            task = self.work.get()
            if task is None:
                return
            actor, frame, tokens, queued_at = task
            if tracer is not None:
                tracer.wait_span(actor.name, frame, queued_at, clock())
            outcome = self._execute(actor, frame, tokens)
            with self.lock:
                self._complete_locked(actor, frame, outcome)
                if self._finished_locked():
                    self.lock.notify_all()

    def _execute(self, actor: _Actor, frame: int, tokens: dict[str, Any] | None) -> Any:
        """Run one frame of ``actor`` (no lock held). Returns the status."""
        if actor.source:
            if self.flag.requested:
                return INTERRUPTED
            actor.slots[:] = [ABSENT] * len(actor.slots)
            steps = actor.steps
        else:
            if any(v is SKIP for v in tokens.values()):
                return SKIPPED
            for port, value in tokens.items():
                actor.slots[actor.in_slot[port]] = value
            steps = actor.steps
        self.context.frame = frame  # per thread: what sinks number their files by
        return run_iteration(steps, actor.slots, frame, StopFlag(), self.sched.timing)

    def _complete_locked(self, actor: _Actor, frame: int, status: Any) -> None:
        self.running -= 1
        actor.running = False
        if isinstance(status, CellFailure):
            if self.sched.on_error == "stop":  # frames before this one still finish
                if self.failure is None or frame < self.failure.frame:
                    self.failure = status
                self.end = frame if self.end is None else min(self.end, frame)
                self._try_locked(self.actors)
                return
            self.result.failures.append(status)
            status = SKIPPED
        if actor.source and status in (ENDED, INTERRUPTED):
            self.end = frame if self.end is None else min(self.end, frame)
            self.limit_reached_by = "end-of-stream" if status is ENDED else "interrupt"
            self._try_locked(self.actors)
            return
        if status is ENDED:  # a non-source cell ended the stream: frames from here on go
            self.end = frame if self.end is None else min(self.end, frame)
            self.limit_reached_by = "end-of-stream"
            self._try_locked(self.actors)
        if actor.source:
            self.frame_left[frame] = len(self.actors)
            self.frame_start[frame] = time.perf_counter_ns()
        if status is SKIPPED:
            self.skipped.add(frame)
        names = self.collect_at.get(actor.name)
        if names and status is not SKIPPED:
            got = self.collected.setdefault(frame, {})
            for name in names:
                key = name if actor.source else name.split(".", 1)[1]
                got[name] = actor.slots[actor.out_slot[key]]
        self._deliver_locked(actor, frame, status is SKIPPED)
        actor.next_frame = frame + 1
        self._frame_done_locked(frame)
        self._try_locked([actor, *actor.producers, *(e.consumer for es in
                                                     actor.out_edges.values() for e in es)])

    def _deliver_locked(self, actor: _Actor, frame: int, skipped: bool) -> None:
        for key, edges in actor.out_edges.items():
            value = SKIP if skipped else actor.slots[actor.out_slot[key]]
            for edge in edges:
                c = edge.consumer
                if frame in c.dropped:
                    continue
                if edge.policy == "drop-oldest" and c.count[edge.port] >= edge.capacity:
                    oldest = min(f for f, got in c.pending.items() if edge.port in got)
                    for port in c.pending.pop(oldest):
                        c.count[port] -= 1
                    c.dropped.add(oldest)
                    self.drops[f"{c.name}.{edge.port}"] = self.drops.get(
                        f"{c.name}.{edge.port}", 0) + 1
                c.pending.setdefault(frame, {})[edge.port] = value
                c.count[edge.port] += 1

    def _frame_done_locked(self, frame: int) -> None:
        left = self.frame_left.get(frame)
        if left is None:
            return
        left -= 1
        if left:
            self.frame_left[frame] = left
            return
        del self.frame_left[frame]
        self.result.stats.record_frame(time.perf_counter_ns() - self.frame_start.pop(frame))
        if self.on_frame is not None:
            self.on_frame(frame)

    def _try_locked(self, candidates: Iterable[_Actor]) -> None:
        """Start every candidate that has a complete frame and room downstream; pass on
        frames it must skip without running it."""
        todo = list(candidates)
        while todo:
            actor = todo.pop()
            if actor.running or actor.done:
                continue
            f = actor.next_frame
            if self.end is not None and f >= self.end:
                actor.done = True
                self.n_done += 1
                for fr in [x for x in actor.pending if x >= self.end]:
                    for port in actor.pending.pop(fr):
                        actor.count[port] -= 1
                todo += actor.producers
                continue
            if not actor.source:
                if f in actor.dropped:  # dropped by a drop-oldest queue: pass SKIP on
                    actor.dropped.discard(f)
                    for port in actor.pending.pop(f, {}):
                        actor.count[port] -= 1
                    self.skipped.add(f)
                    self._deliver_locked(actor, f, True)
                    actor.next_frame = f + 1
                    self._frame_done_locked(f)
                    todo += [actor, *actor.producers,
                             *(e.consumer for es in actor.out_edges.values() for e in es)]
                    continue
                got = actor.pending.get(f)
                if got is None or len(got) < len(actor.in_ports):
                    continue
            if any(e.policy == "block" and e.consumer.count[e.port] >= e.capacity
                   for es in actor.out_edges.values() for e in es):
                continue  # back-pressure: wait for room downstream
            tokens = None
            if not actor.source:
                tokens = actor.pending.pop(f)
                for port in tokens:
                    actor.count[port] -= 1
                todo += actor.producers  # room was made upstream
            actor.running = True
            self.running += 1
            self.work.put((actor, f, tokens, time.perf_counter_ns()))

    def finish_collected(self) -> None:
        n = self.result.iterations
        for name in self.collect:
            self.result.collected[name] = [
                ABSENT if f in self.skipped else self.collected.get(f, {}).get(name, ABSENT)
                for f in range(n)]

    def drop_warnings(self) -> list[str]:
        return [f"connection to '{port}' dropped {n} frame(s) (drop-oldest queue full)"
                for port, n in self.drops.items()]
