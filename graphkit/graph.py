"""The checked, immutable graph: nodes (cell class + validated params), edges, and the checks.

A :class:`Graph` is what schedulers run. It is produced from a YAML file by
:func:`graphkit.build.load_graph` or in Python by :class:`GraphBuilder`; both go through
:func:`check_wiring`, which collects every wiring problem (unknown port, type mismatch,
input fed twice, unconnected required input, cycle, unused output) instead of stopping at
the first.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import networkx as nx
import pydantic

from graphkit.cell import Cell
from graphkit.errors import GraphCheckError, Location, Problem, did_you_mean
from graphkit.ports import type_fits, type_name

PYTHON_SOURCE = Location("<python>")


@dataclass(frozen=True)
class Node:
    """A cell in a graph: its id, class, validated params and where it was declared."""

    id: str
    cls: type[Cell]
    params: pydantic.BaseModel
    location: Location = PYTHON_SOURCE
    doc: str = ""
    discard: tuple[str, ...] = ()

    def instantiate(self) -> Cell:
        return self.cls(self.params)

    @property
    def label(self) -> str:
        return f"'{self.id}' ({self.cls.name})"


@dataclass(frozen=True)
class Edge:
    """``src.src_port -> dst.dst_port``."""

    src: str
    src_port: str
    dst: str
    dst_port: str
    location: Location = PYTHON_SOURCE

    def __str__(self) -> str:
        return f"{self.src}.{self.src_port} -> {self.dst}.{self.dst_port}"


@dataclass(frozen=True)
class Graph:
    """A checked DAG of cells. Build it with :func:`load_graph` or :class:`GraphBuilder`."""

    name: str
    nodes: Mapping[str, Node]
    edges: tuple[Edge, ...]
    warnings: tuple[Problem, ...] = ()
    source: str = "<python>"
    doc: str = ""
    args: Mapping[str, Any] = field(default_factory=dict)

    @cached_property
    def nx(self) -> nx.MultiDiGraph:
        """The graph as a networkx MultiDiGraph (node attribute ``node``, edge ``edge``)."""
        g = nx.MultiDiGraph(name=self.name)
        for nid, node in self.nodes.items():
            g.add_node(nid, node=node)
        for e in self.edges:
            g.add_edge(e.src, e.dst, edge=e, src_port=e.src_port, dst_port=e.dst_port)
        return g

    @cached_property
    def order(self) -> tuple[str, ...]:
        """Topological order; ties broken by declaration order, so runs are reproducible."""
        rank = {nid: i for i, nid in enumerate(self.nodes)}
        return tuple(nx.lexicographical_topological_sort(self.nx, key=rank.__getitem__))

    def incoming(self, node_id: str) -> list[Edge]:
        return [e for e in self.edges if e.dst == node_id]

    def outgoing(self, node_id: str) -> list[Edge]:
        return [e for e in self.edges if e.src == node_id]


def _port_list(ports: Iterable[Any]) -> str:
    names = [p.name for p in ports]
    return ", ".join(names) if names else "none"


def check_wiring(nodes: Mapping[str, Node], edges: Iterable[Edge],
                 exposed_hint: Mapping[tuple[str, str], str] | None = None,
                 broken: Iterable[str] = ()) -> tuple[list[Edge], list[Problem]]:
    """Check edges against the cells' declared ports; return the valid edges and problems.

    ``exposed_hint`` maps an inner (cell, input) to the exposed sub-graph port that reaches
    it, to say so when that input is left unconnected. Edges touching a ``broken`` cell (one
    already reported as unknown or misconfigured) are not checked, so no error is reported
    twice.
    """
    problems: list[Problem] = []
    good: list[Edge] = []
    fed: dict[tuple[str, str], Edge] = {}
    broken = set(broken)
    edges = list(edges)
    named_in: set[tuple[str, str]] = set()  # ports named by an edge, valid or not
    named_out: set[tuple[str, str]] = set()
    for e in edges:
        named_out.add((e.src, e.src_port))
        named_in.add((e.dst, e.dst_port))
        if e.src in broken or e.dst in broken:
            continue
        ok = True
        for nid in (e.src, e.dst):
            if nid not in nodes:
                problems.append(Problem("unknown-cell-id", f"connection '{e}' names cell "
                                        f"'{nid}', which is not in the graph"
                                        f"{did_you_mean(nid, nodes)}", e.location))
                ok = False
        if not ok:
            continue
        src, dst = nodes[e.src], nodes[e.dst]
        out = src.cls.output_port(e.src_port)
        inp = dst.cls.input_port(e.dst_port)
        if out is None:
            hint = did_you_mean(e.src_port, [p.name for p in src.cls.outputs])
            problems.append(Problem("unknown-port", f"cell {src.label} has no output "
                                    f"'{e.src_port}'{hint} (outputs: "
                                    f"{_port_list(src.cls.outputs)})", e.location))
            ok = False
        if inp is None:
            hint = did_you_mean(e.dst_port, [p.name for p in dst.cls.inputs])
            problems.append(Problem("unknown-port", f"cell {dst.label} has no input "
                                    f"'{e.dst_port}'{hint} (inputs: "
                                    f"{_port_list(dst.cls.inputs)})", e.location))
            ok = False
        if not ok:
            continue
        if not type_fits(out.type, inp.type):
            problems.append(Problem(
                "type-mismatch", f"'{e.src}.{e.src_port}' ({type_name(out.type)}) cannot "
                f"feed '{e.dst}.{e.dst_port}' ({type_name(inp.type)})", e.location))
            continue
        key = (e.dst, e.dst_port)
        if key in fed:
            first = fed[key]
            problems.append(Problem("input-fed-twice", f"input '{e.dst}.{e.dst_port}' is "
                                    f"fed twice: by '{first.src}.{first.src_port}' (at "
                                    f"{first.location}) and by '{e.src}.{e.src_port}'; "
                                    "an input takes one connection", e.location))
            continue
        fed[key] = e
        good.append(e)

    for nid, node in nodes.items():
        for port in node.cls.inputs:
            if port.required and (nid, port.name) not in named_in:
                hint = ""
                if exposed_hint and (nid, port.name) in exposed_hint:
                    hint = f" (exposed as '{exposed_hint[nid, port.name]}')"
                problems.append(Problem("unconnected-input", f"required input "
                                        f"'{nid}.{port.name}'{hint} of {node.cls.name} is "
                                        f"not connected ({type_name(port.type)}"
                                        f"{': ' + port.doc if port.doc else ''})",
                                        node.location))
    problems.extend(_cycle_problems(nodes, good))
    for nid, node in nodes.items():
        for port in node.cls.outputs:
            if (nid, port.name) not in named_out and port.name not in node.discard:
                problems.append(Problem("unused-output", f"output '{nid}.{port.name}' is "
                                        "not connected (list it under 'discard:' to say "
                                        "that is intended)", node.location,
                                        severity="warning"))
        for name in node.discard:
            if node.cls.output_port(name) is None:
                problems.append(Problem("unknown-port", f"'discard' names '{name}', which "
                                        f"is not an output of {node.label}"
                                        f"{did_you_mean(name, [p.name for p in node.cls.outputs])}",
                                        node.location))
    return good, problems


def _cycle_problems(nodes: Mapping[str, Node], edges: list[Edge]) -> list[Problem]:
    g = nx.MultiDiGraph()
    g.add_nodes_from(nodes)
    for e in edges:
        g.add_edge(e.src, e.dst, edge=e)
    problems = []
    seen: set[frozenset[str]] = set()
    for component in nx.strongly_connected_components(g):
        if len(component) == 1:
            (only,) = component
            if not g.has_edge(only, only):
                continue
        key = frozenset(component)
        if key in seen:
            continue
        seen.add(key)
        cycle = nx.find_cycle(g.subgraph(component))
        hops = [g.edges[u, v, k]["edge"] for u, v, k in cycle]
        path = " -> ".join([h.src for h in hops] + [hops[0].src])
        via = "; ".join(str(h) for h in hops)
        problems.append(Problem("cycle", f"cycle {path} (via {via}); a graph must be "
                                "acyclic: remove one of these connections",
                                hops[0].location))
    return problems


class GraphBuilder:
    """Build a :class:`Graph` in Python, with the same checks as graph files.

    >>> from graphkit.builtins import Constant, Print
    >>> b = GraphBuilder("hello")
    >>> b.add("two", Constant, value=2).add("show", Print)
    GraphBuilder('hello', 2 cells)
    >>> b.connect("two.value", "show.value")
    GraphBuilder('hello', 2 cells)
    >>> b.build().order
    ('two', 'show')
    """

    def __init__(self, name: str = "graph"):
        self.name = name
        self._nodes: dict[str, Node] = {}
        self._edges: list[Edge] = []
        self._problems: list[Problem] = []

    def __repr__(self) -> str:
        return f"GraphBuilder({self.name!r}, {len(self._nodes)} cells)"

    def add(self, node_id: str, cls: type[Cell], discard: Iterable[str] = (),
            **params: Any) -> GraphBuilder:
        if node_id in self._nodes:
            self._problems.append(Problem("duplicate-id", f"cell id '{node_id}' is used "
                                          "twice", PYTHON_SOURCE))
            return self
        try:
            model = cls.Params.model_validate(params)
        except pydantic.ValidationError as err:
            self._problems.extend(param_problems(node_id, cls, err, lambda _: PYTHON_SOURCE))
            return self
        self._nodes[node_id] = Node(node_id, cls, model, discard=tuple(discard))
        return self

    def connect(self, src: str, *dsts: str) -> GraphBuilder:
        s_id, _, s_port = src.partition(".")
        for dst in dsts:
            d_id, _, d_port = dst.partition(".")
            self._edges.append(Edge(s_id, s_port, d_id, d_port))
        return self

    def build(self) -> Graph:
        edges, problems = check_wiring(self._nodes, self._edges)
        problems = self._problems + problems
        if any(p.severity == "error" for p in problems):
            raise GraphCheckError(problems)
        return Graph(self.name, dict(self._nodes), tuple(edges),
                     tuple(p for p in problems if p.severity != "error"))


def param_problems(node_id: str, cls: type[Cell], err: pydantic.ValidationError,
                   where: Any) -> list[Problem]:
    """Turn a pydantic error on a cell's params into located, readable problems.

    ``where(param_name)`` gives the location of that param (or of the cell).
    """
    problems = []
    fields = cls.Params.model_fields
    for e in err.errors():
        name = str(e["loc"][0]) if e["loc"] else ""
        sub = "".join(f"[{x!r}]" if isinstance(x, int) else f".{x}" for x in e["loc"][1:])
        label = f"cell '{node_id}' ({cls.name})"
        if e["type"] == "extra_forbidden":
            msg = (f"{label} has no param '{name}'{did_you_mean(name, fields)} "
                   f"(params: {', '.join(fields) or 'none'}; see graphkit inspect "
                   f"{cls.name})")
        elif e["type"] == "missing":
            doc = fields[name].description if name in fields else ""
            msg = (f"param '{name}' of {label} lacks its item {sub}" if sub else
                   f"{label} needs param '{name}'") + (f": {doc}" if doc else "")
        else:
            text = e["msg"]
            for old, new in (("Input should be", "must be"), ("Value error, ", ""),
                             ("Input should", "must")):
                text = text.replace(old, new)
            if not name:  # a rule about several params together
                msg = f"{label} params: {text}"
            else:
                msg = f"param '{name}{sub}' of {label} {text[:1].lower()}{text[1:]}; " \
                      f"got {e.get('input')!r}"
        problems.append(Problem("invalid-param", msg, where(name)))
    return problems
