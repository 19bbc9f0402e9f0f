"""A graph compiled for execution: cells instantiated, ports bound to value slots.

Every output port gets one slot in a flat list; a step reads its inputs from slots (or
its declared defaults) and writes its outputs to slots. Values pass by reference. A slot
holds :data:`ABSENT` when its producer did not run or left that output out this
iteration; a cell with an absent *required* input is not run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from graphkit.cell import Cell
from graphkit.errors import CellFailure
from graphkit.graph import Graph
from graphkit.timing import CellTiming


class _Absent:
    __slots__ = ()

    def __repr__(self) -> str:
        return "ABSENT"


ABSENT: Any = _Absent()


@dataclass(eq=False)
class Step:
    """One cell's place in the plan.

    ``bindings``: (input name, slot index or -1 for unconnected, required, default).
    ``outs``: (output name, slot index).
    """

    node_id: str
    cell: Cell
    bindings: tuple[tuple[str, int, bool, Any], ...]
    outs: tuple[tuple[str, int], ...]
    timing: CellTiming
    process: Any = field(init=False)

    def __post_init__(self) -> None:
        self.process = self.cell.process


@dataclass
class Plan:
    """Steps in topological order and the slot table they share."""

    graph: Graph
    steps: list[Step]
    n_slots: int
    slot_of: dict[tuple[str, str], int]


def compile_plan(graph: Graph, cells: Mapping[str, Cell] | None = None) -> Plan:
    """Instantiate each node's cell (unless given in ``cells``) and bind ports to slots."""
    slot_of: dict[tuple[str, str], int] = {}
    for nid in graph.order:
        for port in graph.nodes[nid].cls.outputs:
            slot_of[(nid, port.name)] = len(slot_of)
    feeding = {(e.dst, e.dst_port): slot_of[(e.src, e.src_port)] for e in graph.edges}
    steps = []
    for nid in graph.order:
        node = graph.nodes[nid]
        cell = cells[nid] if cells and nid in cells else _instantiate(node)
        bindings = tuple((p.name, feeding.get((nid, p.name), -1), p.required, p.default)
                         for p in node.cls.inputs)
        outs = tuple((p.name, slot_of[(nid, p.name)]) for p in node.cls.outputs)
        steps.append(Step(nid, cell, bindings, outs, CellTiming(nid, node.cls.name)))
    return Plan(graph, steps, len(slot_of), slot_of)


def start_steps(steps: list[Step], context: Any, started: list[Step]) -> None:
    """Give each step's cell the run context and its id, then ``start()`` it, appending
    it to ``started`` (so a failure part-way stops exactly those). A failing start is a
    :class:`CellFailure` naming the cell."""
    for step in steps:
        step.cell.context = context
        step.cell.node_id = step.node_id
        try:
            step.cell.start()
        except Exception as err:
            raise CellFailure(step.node_id, type(step.cell).name, -1, "start", "",
                              err) from err
        started.append(step)


def stop_steps(started: list[Step], result: Any) -> None:
    """``stop()`` the started cells in reverse order; a failing stop is recorded in
    ``result`` (a RunResult) and the others are still stopped."""
    for step in reversed(started):
        try:
            step.cell.stop()
        except Exception as err:  # keep stopping the others
            result.failures.append(CellFailure(step.node_id, type(step.cell).name, -1,
                                               "stop", "", err))
            result.stopped_by = "error"
    started.clear()


def _instantiate(node: Any) -> Cell:
    try:
        return node.instantiate()
    except Exception as err:
        raise CellFailure(node.id, node.cls.name, -1, "construction", "", err) from err


def summarize_value(value: Any, limit: int = 80) -> str:
    """A short description of a value for error messages: type, shape/dtype or length."""
    if value is ABSENT:
        return "absent"
    shape = getattr(value, "shape", None)
    if shape is not None and hasattr(value, "dtype"):
        return f"{type(value).__name__} shape={tuple(shape)} dtype={value.dtype}"
    if hasattr(value, "__len__") and not isinstance(value, str | bytes):
        try:
            return f"{type(value).__name__} len={len(value)}"
        except TypeError:
            pass
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
