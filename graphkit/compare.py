"""``graphkit compare``: run variants of one graph on identical frames and compare quality
against time.

A variant is a set of ``--set`` overrides; ``--vary cell.key=a,b`` makes one variant per
value and several ``--vary`` options multiply. Quality comes from evaluation cells — any
output port named ``metrics`` carrying a dict of numbers per frame (e.g.
``SegmentationScore``) — averaged over the frames; time is each cell's mean ``process``
time, summed into ms per frame (sources and evaluation cells left out). Unless a variant changes a source, the sources are run
once and their frames replayed to every variant from memory, so the variants see the
very same data and the source's own time is left out of the comparison.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graphkit.build import Override, load_graph
from graphkit.cell import Cell, EndOfStream, RunContext
from graphkit.errors import CellFailure, GraphCheckError, GraphkitError, UsageError
from graphkit.graph import Graph
from graphkit.schedulers.plan import ABSENT, compile_plan
from graphkit.schedulers.sequential import ENDED, SKIPPED, RunResult, StopFlag, run_iteration

METRICS_PORT = "metrics"
MAX_CACHED_FRAMES = 1000


@dataclass
class Variant:
    """One configuration: a name for tables and the ``--set`` overrides that make it."""

    name: str
    sets: list[str]


@dataclass
class VariantResult:
    variant: Variant
    frames: int = 0
    metrics: dict[str, float] = field(default_factory=dict)  # mean over scored frames
    scored_frames: int = 0
    ms_per_frame: float = 0.0  # sum over cells of total process time / frames
    cell_ms: dict[str, float] = field(default_factory=dict)  # mean ms per call
    failures: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.variant.name, "sets": self.variant.sets, "frames": self.frames,
                "metrics": self.metrics, "scored_frames": self.scored_frames,
                "ms_per_frame": self.ms_per_frame, "cell_ms": self.cell_ms,
                "failures": self.failures, "warnings": self.warnings}


def split_values(text: str) -> list[str]:
    """Split ``a,b,[1,2]`` at the commas outside brackets and quotes."""
    parts, depth, quote, current = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(current))
            current = []
            continue
        current.append(ch)
    parts.append("".join(current))
    return [p.strip() for p in parts]


def make_variants(varies: list[str]) -> list[Variant]:
    """The cartesian product of ``--vary cell.key=v1,v2`` options, in the order given."""
    axes = []
    for text in varies:
        target, eq, raw = text.partition("=")
        try:
            Override.parse(text)
        except ValueError as err:
            raise UsageError(str(err).replace("--set", "--vary")) from err
        values = split_values(raw)
        if not eq or not all(values):
            raise UsageError(f"--vary '{text}' must look like cell.param=v1,v2 (no empty "
                             "values)")
        if len(set(values)) != len(values):
            raise UsageError(f"--vary '{text}' lists a value twice")
        axes.append((target.strip(), values))
    if not axes:
        raise UsageError("give at least one --vary cell.param=v1,v2 (or cell.cell=A,B)")
    targets = [t for t, _ in axes]
    if len(set(targets)) != len(targets):
        raise UsageError("two --vary options set the same cell.param; list all its values "
                         "in one")
    short = [t.rsplit("/", 1)[-1] for t in targets]  # sub-graph prefixes left out of names
    names = short if len(set(short)) == len(short) else targets
    variants = []
    for combo in itertools.product(*(values for _, values in axes)):
        variants.append(Variant(", ".join(f"{n}={v}" for n, v in zip(names, combo)),
                                [f"{t}={v}" for t, v in zip(targets, combo)]))
    return variants


def load_variants(path: str | Path, variants: list[Variant], base_sets: list[str],
                  args: dict[str, Any], allow_import: bool = False) -> list[Graph]:
    """Load and check every variant before anything runs; all problems are reported
    together, each with the variant it belongs to."""
    if not Path(path).is_file():
        raise UsageError(f"graph file '{path}' does not exist")
    graphs, problems = [], []
    for v in variants:
        try:
            graphs.append(load_graph(path, args=args, overrides=[*base_sets, *v.sets],
                                     allow_import=allow_import))
        except GraphCheckError as err:
            problems += [dataclasses.replace(p, message=f"[variant {v.name}] {p.message}")
                         for p in err.problems]
    if problems:
        raise GraphCheckError(problems)
    return graphs


def metric_ports(graph: Graph) -> list[str]:
    """Every ``cell.metrics`` output of the graph (what evaluation cells emit)."""
    return [f"{nid}.{p.name}" for nid in graph.order
            for p in graph.nodes[nid].cls.outputs if p.name == METRICS_PORT]


def source_ids(graph: Graph) -> list[str]:
    return [nid for nid in graph.order if not graph.nodes[nid].cls.inputs]


class Replay(Cell):
    """Feeds the outputs a source produced, frame by frame, from memory; then ends."""

    def __init__(self, frames: list[dict[str, Any]]):
        super().__init__()
        self._frames = frames
        self._next = 0

    def start(self) -> None:
        self._next = 0

    def process(self, **_: Any) -> dict[str, Any]:
        if self._next >= len(self._frames):
            raise EndOfStream
        out = self._frames[self._next]
        self._next += 1
        return {k: v for k, v in out.items() if v is not ABSENT}


def record_sources(graph: Graph, frames: int | None) -> dict[str, list[dict[str, Any]]]:
    """Run ``graph``'s sources alone for ``frames`` frames (or to their end) and keep
    their outputs: what every variant is then fed."""
    plan = compile_plan(graph, None)
    steps = [s for s in plan.steps if not s.bindings]
    limit = frames if frames is not None else MAX_CACHED_FRAMES + 1
    context = RunContext(".", graph.name)
    recorded: dict[str, list[dict[str, Any]]] = {s.node_id: [] for s in steps}
    slots: list[Any] = [ABSENT] * plan.n_slots
    for step in steps:
        step.cell.context, step.cell.node_id = context, step.node_id
        step.cell.start()
    try:
        for frame in range(limit):
            context.frame = frame
            status = run_iteration(steps, slots, frame, StopFlag(), False)
            if isinstance(status, CellFailure):
                raise status
            if status is ENDED:
                break
            if frames is None and frame == MAX_CACHED_FRAMES:
                raise UsageError(f"the sources give more than {MAX_CACHED_FRAMES} frames; "
                                 "say how many to compare with --frames N")
            for s in steps:
                recorded[s.node_id].append({name: slots[idx] for name, idx in s.outs})
    finally:
        for step in reversed(steps):
            step.cell.stop()
    return recorded


def summarize_run(variant: Variant, result: Any, ports: list[str], sources: list[str]
                  ) -> VariantResult:
    out = VariantResult(variant, frames=result.iterations)
    sums: dict[str, list[float]] = {}
    plain = len(ports) == 1  # one evaluation cell: metric names without its id
    for port in ports:
        prefix = "" if plain else port.rsplit(".", 1)[0] + "."
        for value in result.collected.get(port, []):
            if not isinstance(value, dict):
                continue
            for key, number in value.items():
                if isinstance(number, int | float) and math.isfinite(number):
                    sums.setdefault(prefix + str(key), []).append(float(number))
        out.scored_frames = max(out.scored_frames, sum(
            isinstance(v, dict) for v in result.collected.get(port, [])))
    out.metrics = {k: sum(v) / len(v) for k, v in sums.items()}
    frames = max(result.iterations, 1)
    for nid, t in result.stats.cells.items():
        out.cell_ms[nid] = t.total_ns / t.calls * 1e-6 if t.calls else 0.0
    left_out = set(sources) | {p.rsplit(".", 1)[0] for p in ports}
    out.ms_per_frame = sum(t.total_ns for nid, t in result.stats.cells.items()
                           if nid not in left_out) * 1e-6 / frames
    out.failures = [str(f) for f in result.failures]
    out.warnings = list(result.warnings)
    return out


def run_compare(path: str | Path, variants: list[Variant], *, frames: int | None,
                out_dir: Path, base_sets: list[str] | None = None,
                args: dict[str, Any] | None = None, allow_import: bool = False,
                scheduler: Any = None, on_variant: Callable[[VariantResult], None] | None
                = None, on_frame: Callable[[int], None] | None = None
                ) -> list[VariantResult]:
    """Run each variant on the same frames; each writes its sinks into ``out_dir/vNN``.

    Without ``scheduler`` the variants run here in lock-step — frame 0 through every
    variant, then frame 1, … — so a slow spell of the machine hits them all alike, and
    unless a variant changes a source, the sources' frames are recorded once and
    replayed to every variant. With a scheduler (e.g. ``DaskScheduler``) the variants
    run one after another, each spread over its workers. Failing frames are skipped and
    reported per variant.
    """
    graphs = load_variants(path, variants, base_sets or [], args or {}, allow_import)
    contexts = [RunContext(out_dir / f"v{k + 1:02d}", g.name) for k, g in enumerate(graphs)]
    if scheduler is None:
        results = _lock_step(variants, graphs, contexts, frames, on_frame)
        for r in results:
            if on_variant is not None:
                on_variant(r)
        return results
    results = []
    for variant, graph, context in zip(variants, graphs, contexts):
        ports = metric_ports(graph)
        try:
            result = scheduler.run(graph, frames=frames, context=context, collect=ports)
        except CellFailure as err:
            result = err.result  # type: ignore[attr-defined]
        except GraphkitError as err:  # a distributed run stopped at a failing frame
            result = RunResult(stopped_by="error")
            result.failures.append(err)  # type: ignore[arg-type]
        summary = summarize_run(variant, result, ports, source_ids(graph))
        results.append(summary)
        if on_variant is not None:
            on_variant(summary)
    return results


def _lock_step(variants: list[Variant], graphs: list[Graph], contexts: list[RunContext],
               frames: int | None, on_frame: Callable[[int], None] | None = None
               ) -> list[VariantResult]:
    sources = source_ids(graphs[0])
    touched = {s.split(".", 1)[0] for v in variants for s in v.sets}
    recorded = None if touched & set(sources) else record_sources(graphs[0], frames)
    runs = []
    for graph, context in zip(graphs, contexts):
        cells = {nid: Replay(recorded[nid]) for nid in sources} if recorded else None
        plan = compile_plan(graph, cells)
        result = RunResult()
        result.stats.cells = {s.node_id: s.timing for s in plan.steps}
        ports = metric_ports(graph)
        result.collected = {p: [] for p in ports}
        runs.append((plan, context, result, ports, [ABSENT] * plan.n_slots))
    started: list[Any] = []
    try:
        for plan, context, *_ in runs:
            for step in plan.steps:
                step.cell.context, step.cell.node_id = context, step.node_id
                step.cell.start()
                started.append(step)
        live = list(range(len(runs)))
        frame = 0
        while live and (frames is None or frame < frames):
            for k in list(live):
                plan, context, result, ports, slots = runs[k]
                context.frame = frame
                status = run_iteration(plan.steps, slots, frame, StopFlag(), True)
                if status is ENDED:
                    result.stopped_by = "end-of-stream"
                    live.remove(k)
                    continue
                if isinstance(status, CellFailure):
                    result.failures.append(status)
                    status = SKIPPED
                result.iterations += 1
                result.skipped += status is SKIPPED
                for port in ports:
                    idx = plan.slot_of[tuple(port.split(".", 1))]
                    result.collected[port].append(ABSENT if status is SKIPPED
                                                  else slots[idx])
            if on_frame is not None:
                on_frame(frame)
            frame += 1
    finally:
        for step in reversed(started):
            step.cell.stop()
    out = []
    for variant, (plan, context, result, ports, _) in zip(variants, runs):
        result.warnings = context.warning_lines()
        out.append(summarize_run(variant, result, ports, sources))
    return out


def metric_names(results: list[VariantResult]) -> list[str]:
    names: list[str] = []
    for r in results:
        names += [k for k in r.metrics if k not in names]
    return names


def choose_metric(results: list[VariantResult], wanted: str | None) -> str | None:
    names = metric_names(results)
    if wanted is not None:
        if wanted not in names:
            raise UsageError(f"--metric '{wanted}' is not among the metrics the variants "
                             f"emitted: {names or 'none'}")
        return wanted
    for preferred in ("F", "score.F"):
        if preferred in names:
            return preferred
    return next((n for n in names if not n.endswith("objects")), names[0] if names else None)


def table_rows(results: list[VariantResult]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the comparison table (metrics, ms per frame, failures)."""
    names = metric_names(results)
    header = ["variant", *names, "ms/frame", "frames", "failures"]
    rows = []
    for r in results:
        cells = [f"{r.metrics[n]:.3f}" if n in r.metrics else "–" for n in names]
        rows.append([r.variant.name, *cells, f"{r.ms_per_frame:.1f}", str(r.frames),
                     str(len(r.failures))])
    return header, rows


def to_markdown(graph_file: str, results: list[VariantResult]) -> str:
    header, rows = table_rows(results)
    lines = [f"# graphkit compare: {graph_file}", "",
             "| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    cells = sorted({c for r in results for c in r.cell_ms})
    lines += ["", "Mean ms per call of each cell:", "",
              "| cell | " + " | ".join(f"v{i + 1:02d}" for i in range(len(results))) + " |",
              "|" + " --- |" * (len(results) + 1)]
    for c in cells:
        lines.append(f"| {c} | " + " | ".join(
            f"{r.cell_ms[c]:.2f}" if c in r.cell_ms else "–" for r in results) + " |")
    lines += ["", "Variants:", ""]
    lines += [f"- v{i + 1:02d}: `{r.variant.name}`" for i, r in enumerate(results)]
    return "\n".join(lines) + "\n"


def plot(results: list[VariantResult], metric: str | None, path: Path) -> None:
    """PNG of quality against time, one labelled point per variant (bars of ms/frame when
    no evaluation cell emitted metrics)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5 + 0.22 * len(results)), dpi=120)
    labels = [f"v{i + 1:02d}" for i in range(len(results))]
    colors = plt.get_cmap("tab10")
    if metric is None:
        ax.bar(labels, [r.ms_per_frame for r in results],
               color=[colors(i % 10) for i in range(len(results))])
        ax.set_ylabel("ms per frame")
        ax.set_title("time per frame (no metrics emitted)")
        for i, r in enumerate(results):
            ax.bar([], [], color=colors(i % 10), label=f"{labels[i]}: {r.variant.name}")
    else:
        for i, (label, r) in enumerate(zip(labels, results)):
            x, y = r.ms_per_frame, r.metrics.get(metric, float("nan"))
            ax.scatter([x], [y], s=50, color=colors(i % 10), zorder=3,
                       label=f"{label}: {r.variant.name}")
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(5, 5),
                        fontsize=8)
        ax.set_xlabel("ms per frame (sum of cell times)")
        ax.set_ylabel(metric)
        ax.set_title(f"{metric} against time")
        ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def write_reports(graph_file: str, results: list[VariantResult], metric: str | None,
                  out_dir: Path) -> dict[str, Path]:
    """compare.json, compare.md and compare.png in ``out_dir``."""
    from graphkit.atomic import atomic_write_text
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "compare.json", "markdown": out_dir / "compare.md",
             "plot": out_dir / "compare.png"}
    atomic_write_text(paths["json"], json.dumps(
        {"graph": graph_file, "metric": metric,
         "variants": [r.as_dict() for r in results]}, indent=2) + "\n")
    atomic_write_text(paths["markdown"], to_markdown(graph_file, results))
    plot(results, metric, paths["plot"])
    return paths
