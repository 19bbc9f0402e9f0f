"""The cell library's own contract checks, added to ``graphkit.testing.check_cell``.

``check_empty_cloud``: a cell whose required inputs are all point clouds must accept an
empty cloud (no crash; an empty result), as robots meet empty frames.
``graph_examples``: the example inputs of every cell, recorded from one frame of each
shipped graph, so ``check_cell`` runs each cell's ``start/process/stop`` on real values.
"""

from __future__ import annotations

import copy
import functools
import tempfile
from typing import Any

import numpy as np

from cells.types import PointCloud
from graphkit import Cell, RunContext
from graphkit.ports import type_fits
from graphkit.testing import register_check, register_examples


@register_check
def check_empty_cloud(cls: type[Cell]) -> None:
    required = [p for p in cls.inputs if p.required]
    if not required or not all(p.type is not Any and type_fits(PointCloud, p.type)
                               for p in required):
        return
    if any(f.is_required() for f in cls.Params.model_fields.values()):
        return
    cell = cls()
    with tempfile.TemporaryDirectory() as tmp:
        cell.context = RunContext(tmp)
        cell.start()
        try:
            empty = PointCloud(np.zeros((0, 3), np.float32))
            inputs = {p.name: p.default for p in cls.inputs if not p.required}
            inputs.update({p.name: empty for p in required})
            cell.process(**inputs)
        finally:
            cell.stop()


# -- examples for every cell: the inputs its shipped graphs give it --------------------------

@functools.cache
def recorded_inputs() -> dict[str, list[tuple[str, Any, dict[str, Any]]]]:
    """Cell class name → [(node id, params, inputs)], the first frame's inputs of every
    node of every shipped graph (``graphs/*.yaml``, one frame of the simulated Kinect each:
    a live ROS 2 source is swapped for it), recorded as the cells received them."""
    from importlib import resources

    from graphkit.build import is_subgraph, load_graph
    from graphkit.schedulers.sequential import SequentialScheduler

    recorded: dict[str, list[tuple[str, Any, dict[str, Any]]]] = {}

    class Recorder:
        def wrap(self, step: Any) -> None:
            process, cell = step.process, step.cell

            def observed(**kwargs: Any) -> Any:
                seen = recorded.setdefault(type(cell).name, [])
                if not any(nid == step.node_id for nid, _, _ in seen):
                    seen.append((step.node_id, cell.params, copy.deepcopy(kwargs)))
                return process(**kwargs)

            step.process = observed

    folder = resources.files("cells.graphs")
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if not entry.name.endswith(".yaml") or entry.name == "hello.yaml":
            continue
        with resources.as_file(entry) as path, tempfile.TemporaryDirectory() as out:
            if is_subgraph(path):  # run by the graphs that include it
                continue
            graph = load_graph(path)
            live = [nid for nid, n in graph.nodes.items()
                    if getattr(n.params, "backend", None) == "ros2"]
            if live:
                graph = load_graph(path, overrides=[f"{nid}.backend=sim" for nid in live])
            SequentialScheduler(observers=[Recorder()]).run(
                graph, frames=1, context=RunContext(out, graph.name))
    return recorded


def _signature(cls: type[Cell]) -> tuple[tuple[str, Any], ...]:
    return tuple((p.name, p.type) for p in cls.inputs)


@register_examples
def graph_examples(cls: type[Cell]) -> list[tuple[Any, dict[str, Any]]]:
    """(params, inputs) for ``cls`` from the shipped graphs: the inputs its own nodes
    received; else, for a cell that swaps in for another (the same input ports), that
    one's inputs with default params; else each input port filled by a recorded value of
    its type."""
    from graphkit.registry import default_registry
    recorded = recorded_inputs()
    if cls.name in recorded:
        return [(params, inputs) for _, params, inputs in recorded[cls.name]]
    if any(f.is_required() for f in cls.Params.model_fields.values()):
        return []
    registry = default_registry()
    for name, seen in recorded.items():
        if name in registry and _signature(registry.get(name)) == _signature(cls):
            return [(cls.Params(), seen[0][2])]
    pool = [v for seen in recorded.values() for _, _, inputs in seen for v in inputs.values()]
    inputs = {}
    for port in cls.inputs:
        value = next((v for v in pool if v is not None and type_fits(type(v), port.type)),
                     None)
        if value is None and port.required:
            return []
        inputs[port.name] = value if value is not None else port.default
    return [(cls.Params(), inputs)]
