"""Run a graph over many frames on a Dask cluster (``distributed``); same results as the
sequential scheduler, in frame order.

Sources that can address frames by index (:class:`graphkit.Seekable` cells:
datasets, file lists, simulated seeds) are split across workers in contiguous chunks;
other sources (bags, devices) are read on the client and their frames sent to the
workers, a bounded number of chunks in flight.
Each worker process builds the graph's cells once (kept in the worker's memory under the
run's token) and runs its frames with the sequential engine; sinks write from the workers
into the run folder, which must be visible to them, except cells with
``placement = "client"`` (console output, one file appended in frame order): the workers
send those cells' inputs back and the client runs them in frame order. Per-cell timings
are merged on the client. A ``LocalCluster`` of processes is the default; ``address`` joins a running
scheduler (``dask scheduler`` / ``dask worker tcp://host:8786``).
"""

from __future__ import annotations

import time
import traceback
import uuid
from dataclasses import dataclass
from typing import Any

from graphkit.cell import RunContext, Seekable
from graphkit.errors import CellFailure, GraphkitError, UsageError
from graphkit.graph import Graph
from graphkit.schedulers.plan import ABSENT, compile_plan, start_steps, stop_steps
from graphkit.schedulers.sequential import (
    ENDED,
    SKIPPED,
    RunResult,
    StopFlag,
    cell_failure,
    run_iteration,
)

_WORKER_PLANS: dict[str, Any] = {}  # per worker process: run token -> (plan, context)


@dataclass
class FrameOutcome:
    """What one frame produced on a worker (picklable)."""

    index: int
    status: str
    values: dict[str, Any]
    failure: str | None = None
    cell: str | None = None
    client_inputs: dict[str, dict[str, Any]] | None = None  # client cell id -> its inputs


def _source_steps(plan: Any) -> list[Any]:
    return [s for s in plan.steps if not s.bindings]


def _client_step_ids(plan: Any) -> set[str]:
    return {s.node_id for s in plan.steps if type(s.cell).placement == "client"}


def _capture(step: Any, captured: dict[str, dict[str, Any]]) -> Any:
    """A stand-in for a client-placed step: records its inputs for the client to run."""
    from dataclasses import replace

    def record(**kwargs: Any) -> None:
        captured[step.node_id] = kwargs

    stand_in = replace(step)
    stand_in.process = record
    return stand_in


def _worker_run(token: str, graph: Graph, out_dir: str, allow_outside: bool,
                indices: list[int], collect: list[str], timing: bool,
                injected: list[dict[int, Any]] | None = None
                ) -> tuple[list[FrameOutcome], dict[str, list[int]], list[str]]:
    """Run frames ``indices`` of ``graph`` on this worker (its cells built once per run).

    With ``injected`` (one {slot: value} per frame, read by the client from streaming
    sources), the sources are not run here: their outputs are the injected values.
    """
    streaming = injected is not None
    entry = _WORKER_PLANS.get(token)
    if entry is None:
        plan = compile_plan(graph)
        context = RunContext(out_dir, graph.name, allow_outside)
        on_client = _client_step_ids(plan)
        if streaming:  # a device stays with the client
            on_client |= {s.node_id for s in _source_steps(plan)}
        captured: dict[str, dict[str, Any]] = {}
        steps, started = [], []
        for step in plan.steps:
            step.cell.context = context
            step.cell.node_id = step.node_id
            if step.node_id in on_client:
                if step.bindings:  # a client sink: its inputs go back to the client
                    steps.append(_capture(step, captured))
                continue
            step.cell.start()
            steps.append(step)
            started.append(step)
        entry = _WORKER_PLANS[token] = (plan, context, steps, started, captured)
    plan, context, steps, started, captured = entry
    slots: list[Any] = [ABSENT] * plan.n_slots
    slot_of = {name: plan.slot_of[tuple(name.split(".", 1))] for name in collect}
    before = {s.node_id: s.timing.calls for s in plan.steps}
    out = []
    for k, i in enumerate(indices):
        if streaming:
            for slot, value in injected[k].items():
                slots[slot] = value
        else:
            for step in _source_steps(plan):
                step.cell.seek(i)
        context.frame = i
        captured.clear()
        status = run_iteration(steps, slots, i, StopFlag(), timing)
        if isinstance(status, CellFailure):
            tb = "".join(traceback.format_exception(status.cause))
            out.append(FrameOutcome(i, "failed", {}, f"{status}\n{tb}", status.cell_id))
            continue
        values = {} if status is SKIPPED else {n: slots[k] for n, k in slot_of.items()}
        out.append(FrameOutcome(i, status, values, client_inputs=dict(captured)))
        if status is ENDED:
            break
    timings = {}
    for s in started:
        new = s.timing.calls - before[s.node_id]  # calls made for this chunk
        timings[s.node_id] = s.timing.samples[-new:] if new else []
    return out, timings, context.warning_lines()


def _worker_stop(token: str) -> None:
    entry = _WORKER_PLANS.pop(token, None)
    if entry is not None:
        for step in reversed(entry[3]):  # the steps that were started
            step.cell.stop()


class DaskScheduler:
    """Spread a graph's frames over Dask workers. ``workers``: processes of a local
    cluster (default 2); ``address``: a running scheduler instead; ``client``: an open
    ``distributed.Client`` to reuse across runs (it is left open)."""

    name = "dask"

    def __init__(self, workers: int | None = None, address: str | None = None,
                 on_error: str = "stop", timing: bool = True, chunk: int = 4,
                 client: Any = None):
        if on_error not in ("stop", "skip"):
            raise GraphkitError(f"on_error must be 'stop' or 'skip'; got {on_error!r}")
        self.workers, self.address, self.client = workers, address, client
        self.on_error, self.timing, self.chunk = on_error, timing, chunk

    def _frame_count(self, graph: Graph, frames: int | None) -> int | None:
        """Frames to run when every source can seek; None when one can only stream."""
        plan = compile_plan(graph)
        counts = []
        for step in _source_steps(plan):
            cell = step.cell
            if not isinstance(cell, Seekable):
                return None
            cell.start()
            try:
                count = cell.frame_count()
            finally:
                cell.stop()
            if count is None:
                return None
            counts.append(count)
        limit = min(counts) if counts else frames
        return limit if frames is None else min(limit or frames, frames)

    def run(self, graph: Graph, *, frames: int | None = None,
            context: RunContext | None = None, collect: list[str] | tuple = (),
            **_: Any) -> RunResult:
        from distributed import Client, LocalCluster
        stateful = [graph.nodes[nid].label for nid in graph.order
                    if graph.nodes[nid].cls.keeps_state(graph.nodes[nid].params)]
        if stateful:
            raise UsageError(f"{', '.join(stateful)} keep(s) state across frames and "
                                 "need every frame in order; the dask scheduler splits "
                                 "frames over workers: run this graph with the sequential "
                                 "or threaded scheduler")
        context = context or RunContext(".", graph.name)
        n = self._frame_count(graph, frames)
        result = RunResult()
        result.collected = {name: [] for name in collect}
        from graphkit.timing import CellTiming
        result.stats.cells = {nid: CellTiming(nid, graph.nodes[nid].cls.name)
                              for nid in graph.order}
        token = uuid.uuid4().hex
        cluster = None if self.address or self.client else LocalCluster(
            n_workers=self.workers or 2, threads_per_worker=1, processes=True,
            dashboard_address=None)
        client = self.client or Client(self.address or cluster)
        streamer = None
        sinks = _ClientSinks(graph, context, self.timing)
        try:
            sinks.start()
            graph_future = client.scatter(graph, broadcast=True)
            args = (token, graph_future, str(context.out_dir), context.allow_outside,
                    list(collect), self.timing)
            if n is not None:
                chunks = [list(range(i, min(i + self.chunk, n)))
                          for i in range(0, n, self.chunk)]
                futures: Any = [client.submit(_worker_run, *args[:4], c, *args[4:],
                                              pure=False) for c in chunks]
            else:  # streaming sources: read here, frames handed to the workers
                streamer = _Streamer(graph, context, frames, self.chunk, result)
                futures = streamer.submit_all(client, args,
                                              2 * max(1, len(client.nthreads())))
            warnings: list[str] = []
            for future in futures:  # in frame order
                outcomes, chunk_timings, chunk_warnings = future.result()
                warnings += [w for w in chunk_warnings if w not in warnings]
                for nid, samples in chunk_timings.items():
                    result.stats.cells[nid].add_samples(samples)
                for o in outcomes:
                    self._take(o, result, collect, sinks)
            result.warnings = warnings + [w for w in context.warning_lines()
                                          if w not in warnings]
            if streamer is not None:
                result.stopped_by = streamer.stopped_by
                for nid, t in streamer.timings.items():
                    result.stats.cells[nid].add_samples(t.samples)
            else:
                result.stopped_by = ("frames" if frames is not None and n == frames
                                     else "end-of-stream")
            for nid, t in sinks.timings.items():
                result.stats.cells[nid].add_samples(t.samples)
        except CellFailure as err:  # a client-side sink failed and on_error is "stop"
            result.stopped_by = "error"
            result.failures.append(err)
            err.result = result  # type: ignore[attr-defined]
            raise
        finally:
            if streamer is not None:
                streamer.stop()
            sinks.stop(result)
            try:
                client.run(_worker_stop, token)
            finally:
                if self.client is None:
                    client.close()
                if cluster is not None:
                    cluster.close()
        return result

    def _take(self, o: FrameOutcome, result: RunResult, collect: Any,
              sinks: _ClientSinks) -> None:
        """Account for one frame's outcome, in frame order; run its client-side sinks."""
        if o.status == "failed":
            failure = GraphkitError(f"frame {o.index} failed in cell "
                                    f"'{o.cell}' on a worker:\n{o.failure}")
            if self.on_error == "stop":
                result.stopped_by = "error"
                raise failure
            result.failures.append(failure)
        elif o.status == ENDED:
            return
        elif o.client_inputs:
            sink_failure = sinks.run(o.index, o.client_inputs)
            if sink_failure is not None:
                if self.on_error == "stop":
                    raise sink_failure
                result.failures.append(sink_failure)
        result.iterations += 1
        ok = o.status not in ("failed", SKIPPED)
        result.skipped += not ok
        for name in collect:
            result.collected[name].append(o.values.get(name, ABSENT) if ok else ABSENT)


class _ClientSinks:
    """The graph's ``placement = "client"`` cells, run on the client in frame order with
    the inputs the workers captured."""

    def __init__(self, graph: Graph, context: RunContext, timing: bool):
        plan = compile_plan(graph)
        ids = _client_step_ids(plan)
        self.steps = [s for s in plan.steps if s.node_id in ids and s.bindings]
        self.context, self.timing = context, timing
        self.timings = {s.node_id: s.timing for s in self.steps}
        self.started: list[Any] = []

    def start(self) -> None:
        start_steps(self.steps, self.context, self.started)

    def run(self, frame: int, inputs: dict[str, dict[str, Any]]) -> CellFailure | None:
        self.context.frame = frame
        for step in self.steps:
            kwargs = inputs.get(step.node_id)
            if kwargs is None:
                continue
            t0 = time.perf_counter_ns()
            try:
                step.process(**kwargs)
            except Exception as err:
                return cell_failure(step, frame, kwargs, err)
            finally:
                if self.timing:
                    step.timing.record(time.perf_counter_ns() - t0)
        return None

    def stop(self, result: RunResult) -> None:
        stop_steps(self.started, result)


class _Streamer:
    """Runs a graph's streaming sources on the client and yields worker futures, keeping
    at most ``window`` chunks in flight (back-pressure on the source)."""

    def __init__(self, graph: Graph, context: RunContext, frames: int | None, chunk: int,
                 result: RunResult):
        self.plan = compile_plan(graph)
        self.sources = _source_steps(self.plan)
        self.frames, self.chunk, self.context = frames, chunk, context
        self.slots: list[Any] = [ABSENT] * self.plan.n_slots
        self.out_slots = [idx for s in self.sources for _, idx in s.outs]
        self.stopped_by = "end-of-stream"
        self.timings = {s.node_id: s.timing for s in self.sources}
        for step in self.sources:
            step.cell.context = context
            step.cell.node_id = step.node_id
            step.cell.start()

    def _read(self, frame: int) -> dict[int, Any] | None:
        status = run_iteration(self.sources, self.slots, frame, StopFlag(), True)
        if isinstance(status, CellFailure):
            raise status
        if status is ENDED:
            return None
        return {idx: self.slots[idx] for idx in self.out_slots}

    def submit_all(self, client: Any, args: tuple, window: int) -> Any:
        from collections import deque
        pending: deque = deque()
        frame = 0
        while True:
            indices, values = [], []
            while len(indices) < self.chunk:
                if self.frames is not None and frame >= self.frames:
                    self.stopped_by = "frames"
                    break
                got = self._read(frame)
                if got is None:
                    break
                indices.append(frame)
                values.append(got)
                frame += 1
            if indices:
                pending.append(client.submit(_worker_run, *args[:4], indices, *args[4:],
                                             values, pure=False))
            while pending and (len(pending) >= window or not indices or
                               len(indices) < self.chunk):
                yield pending.popleft()
            if len(indices) < self.chunk:
                return

    def stop(self) -> None:
        for step in reversed(self.sources):
            step.cell.stop()
