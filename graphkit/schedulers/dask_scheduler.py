"""Run a graph over many frames on a Dask cluster (``distributed``); same results as the
sequential scheduler, in frame order.

Sources that can address frames by index (cells with ``frame_count()`` and ``seek(i)``:
datasets, file lists, simulated seeds) are split across workers in contiguous chunks;
other sources (bags, devices) are read on the client and their frames sent to the
workers, a bounded number of chunks in flight.
Each worker process builds the graph's cells once (kept in the worker's memory under the
run's token) and runs its frames with the sequential engine; sinks write from the workers
into the run folder, which must be visible to them. Per-cell timings are merged on the
client. A ``LocalCluster`` of processes is the default; ``address`` joins a running
scheduler (``dask scheduler`` / ``dask worker tcp://host:8786``).
"""

from __future__ import annotations

import traceback
import uuid
from dataclasses import dataclass
from typing import Any

from graphkit.cell import RunContext
from graphkit.errors import CellFailure, GraphkitError
from graphkit.graph import Graph
from graphkit.schedulers.plan import ABSENT, compile_plan
from graphkit.schedulers.sequential import ENDED, SKIPPED, RunResult, StopFlag, run_iteration

_WORKER_PLANS: dict[str, Any] = {}  # per worker process: run token -> (plan, context)


@dataclass
class FrameOutcome:
    """What one frame produced on a worker (picklable)."""

    index: int
    status: str
    values: dict[str, Any]
    failure: str | None = None
    cell: str | None = None


def _source_steps(plan: Any) -> list[Any]:
    return [s for s in plan.steps if not s.bindings]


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
        sources = {s.node_id for s in _source_steps(plan)}
        for step in plan.steps:
            step.cell.context = context
            step.cell.node_id = step.node_id
            if not (streaming and step.node_id in sources):  # a device stays with the client
                step.cell.start()
        steps = [s for s in plan.steps if s.node_id not in sources] if streaming \
            else plan.steps
        entry = _WORKER_PLANS[token] = (plan, context, steps)
    plan, context, steps = entry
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
        status = run_iteration(steps, slots, i, StopFlag(), timing)
        if isinstance(status, CellFailure):
            tb = "".join(traceback.format_exception(status.cause))
            out.append(FrameOutcome(i, "failed", {}, f"{status}\n{tb}", status.cell_id))
            continue
        values = {} if status is SKIPPED else {n: slots[k] for n, k in slot_of.items()}
        out.append(FrameOutcome(i, status, values))
        if status is ENDED:
            break
    timings = {}
    for s in plan.steps:
        new = s.timing.calls - before[s.node_id]  # calls made for this chunk
        timings[s.node_id] = s.timing.samples[-new:] if new else []
    return out, timings, context.warning_lines()


def _worker_stop(token: str) -> None:
    entry = _WORKER_PLANS.pop(token, None)
    if entry is not None:
        for step in reversed(entry[2]):  # the steps that were started
            step.cell.stop()


class DaskScheduler:
    """Spread a graph's frames over Dask workers. ``workers``: processes of a local
    cluster (default 2); ``address``: a running scheduler instead."""

    name = "dask"

    def __init__(self, workers: int | None = None, address: str | None = None,
                 on_error: str = "stop", timing: bool = True, chunk: int = 4):
        if on_error not in ("stop", "skip"):
            raise GraphkitError(f"on_error must be 'stop' or 'skip'; got {on_error!r}")
        self.workers, self.address = workers, address
        self.on_error, self.timing, self.chunk = on_error, timing, chunk

    def _frame_count(self, graph: Graph, frames: int | None) -> int | None:
        """Frames to run when every source can seek; None when one can only stream."""
        plan = compile_plan(graph)
        counts = []
        for step in _source_steps(plan):
            cell = step.cell
            if not (hasattr(cell, "seek") and hasattr(cell, "frame_count")):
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
        context = context or RunContext(".", graph.name)
        n = self._frame_count(graph, frames)
        result = RunResult()
        result.collected = {name: [] for name in collect}
        from graphkit.timing import CellTiming
        result.stats.cells = {nid: CellTiming(nid, graph.nodes[nid].cls.name)
                              for nid in graph.order}
        token = uuid.uuid4().hex
        cluster = None if self.address else LocalCluster(
            n_workers=self.workers or 2, threads_per_worker=1, processes=True,
            dashboard_address=None)
        client = Client(self.address or cluster)
        streamer = None
        try:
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
                    if o.status == "failed":
                        failure = GraphkitError(f"frame {o.index} failed in cell "
                                                f"'{o.cell}' on a worker:\n{o.failure}")
                        if self.on_error == "stop":
                            result.stopped_by = "error"
                            raise failure
                        result.failures.append(failure)
                        result.skipped += 1
                        for name in collect:
                            result.collected[name].append(ABSENT)
                        result.iterations += 1
                        continue
                    if o.status == ENDED:
                        continue
                    result.iterations += 1
                    result.skipped += o.status == SKIPPED
                    for name in collect:
                        result.collected[name].append(o.values.get(name, ABSENT))
            result.warnings = warnings
            if streamer is not None:
                result.stopped_by = streamer.stopped_by
                for nid, t in streamer.timings.items():
                    result.stats.cells[nid].add_samples(t.samples)
            else:
                result.stopped_by = ("frames" if frames is not None and n == frames
                                     else "end-of-stream")
        finally:
            if streamer is not None:
                streamer.stop()
            try:
                client.run(_worker_stop, token)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        return result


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
