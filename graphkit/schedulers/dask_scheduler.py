"""Run a graph over many frames on a Dask cluster (``distributed``); same results as the
sequential scheduler, in frame order.

Sources that can address frames by index (cells with ``frame_count()`` and ``seek(i)``:
datasets, file lists, simulated seeds) are split across workers in contiguous chunks.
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
                indices: list[int], collect: list[str], timing: bool
                ) -> tuple[list[FrameOutcome], dict[str, list[int]], list[str]]:
    """Run frames ``indices`` of ``graph`` on this worker (its cells built once per run)."""
    entry = _WORKER_PLANS.get(token)
    if entry is None:
        plan = compile_plan(graph)
        context = RunContext(out_dir, graph.name, allow_outside)
        for step in plan.steps:
            step.cell.context = context
            step.cell.node_id = step.node_id
            step.cell.start()
        entry = _WORKER_PLANS[token] = (plan, context)
    plan, context = entry
    slots: list[Any] = [ABSENT] * plan.n_slots
    slot_of = {name: plan.slot_of[tuple(name.split(".", 1))] for name in collect}
    before = {s.node_id: s.timing.calls for s in plan.steps}
    out = []
    for i in indices:
        for step in _source_steps(plan):
            step.cell.seek(i)
        context.frame = i
        status = run_iteration(plan.steps, slots, i, StopFlag(), timing)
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
        for step in reversed(entry[0].steps):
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

    def _frame_count(self, graph: Graph, frames: int | None) -> int:
        plan = compile_plan(graph)
        sources = _source_steps(plan)
        counts = []
        for step in sources:
            cell = step.cell
            if not (hasattr(cell, "seek") and hasattr(cell, "frame_count")):
                raise GraphkitError(f"source '{step.node_id}' ({type(cell).name}) cannot "
                                    "address frames by index; run it with the sequential "
                                    "scheduler")
            cell.start()
            try:
                counts.append(cell.frame_count())
            finally:
                cell.stop()
        known = [c for c in counts if c is not None]
        limit = min(known) if known else None
        if frames is not None:
            limit = frames if limit is None else min(limit, frames)
        if limit is None:
            raise GraphkitError("the sources are endless (or stream in order); give "
                                "--frames N to run them on a cluster")
        return limit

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
        try:
            graph_future = client.scatter(graph, broadcast=True)
            chunks = [list(range(i, min(i + self.chunk, n))) for i in range(0, n, self.chunk)]
            futures = [client.submit(_worker_run, token, graph_future, str(context.out_dir),
                                     context.allow_outside, c, list(collect), self.timing,
                                     pure=False) for c in chunks]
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
            result.stopped_by = "frames" if frames is not None and n == frames else \
                "end-of-stream"
        finally:
            try:
                client.run(_worker_stop, token)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        return result
