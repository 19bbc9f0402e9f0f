"""``graphkit viz FILE --html report.html [--run --frames N]``: one self-contained HTML file.

The page shows the graph laid out in layers (sources on top), each cell's type, doc and
params, and — after a run — per-cell timing on the boxes and in a table; clicking an edge
previews the value it carried in a chosen frame: point clouds in 3D (Plotly, inlined so
the file works offline), images as images, labels coloured, small values as text.
``#edge=cell.port&frame=k`` or ``#cell=id`` in the address selects on load.
"""

from __future__ import annotations

import html
import json
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

import networkx as nx

from graphkit.graph import Graph
from graphkit.ports import type_name

BOX_W, BOX_H, GAP_X, GAP_Y = 215, 42, 24, 46


def layout(graph: Graph) -> dict[str, tuple[float, float]]:
    """Top-left corner of each cell's box: layers by longest path from the sources,
    order within a layer by the barycentre of the cells above (a few sweeps)."""
    g = nx.DiGraph()
    g.add_nodes_from(graph.order)
    g.add_edges_from((e.src, e.dst) for e in graph.edges)
    layer: dict[str, int] = {}
    for nid in graph.order:  # topological: every predecessor has its layer already
        preds = list(g.predecessors(nid))
        layer[nid] = 1 + max(layer[p] for p in preds) if preds else 0
    rows: list[list[str]] = [[] for _ in range(max(layer.values(), default=0) + 1)]
    for nid in graph.order:
        rows[layer[nid]].append(nid)
    for _ in range(4):
        pos = {nid: i for row in rows for i, nid in enumerate(row)}
        for row in rows[1:]:
            row.sort(key=lambda n: (sum(pos[p] for p in g.predecessors(n)) /
                                    max(1, g.in_degree(n)), pos[n]))
            pos.update({nid: i for i, nid in enumerate(row)})
    width = max(len(r) for r in rows) if rows else 1
    out = {}
    for y, row in enumerate(rows):
        offset = (width - len(row)) * (BOX_W + GAP_X) / 2
        for x, nid in enumerate(row):
            out[nid] = (20 + offset + x * (BOX_W + GAP_X), 20 + y * (BOX_H + GAP_Y))
    return out


def _svg(graph: Graph, pos: dict[str, tuple[float, float]],
         timing: dict[str, dict[str, Any]]) -> str:
    width = max((x for x, _ in pos.values()), default=0) + BOX_W + 20
    height = max((y for _, y in pos.values()), default=0) + BOX_H + 20
    parts = [f'<svg id="graph" xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" '
             f'height="{height:.0f}" viewBox="0 0 {width:.0f} {height:.0f}">',
             '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" '
             'markerWidth="7" markerHeight="7" orient="auto-start-reverse">'
             '<path d="M 0 0 L 10 5 L 0 10 z" fill="#777"/></marker></defs>']
    fan: dict[str, int] = {}
    for e in graph.edges:
        (sx, sy), (dx, dy) = pos[e.src], pos[e.dst]
        key = f"{e.src}.{e.src_port}"
        k = fan[e.dst] = fan.get(e.dst, 0) + 1
        x1, y1 = sx + BOX_W / 2, sy + BOX_H
        x2, y2 = dx + BOX_W * k / (len(graph.nodes[e.dst].cls.inputs) + 1), dy
        mid = (y1 + y2) / 2
        d = f"M {x1:.1f} {y1:.1f} C {x1:.1f} {mid:.1f}, {x2:.1f} {mid:.1f}, {x2:.1f} {y2:.1f}"
        title = html.escape(f"{key} → {e.dst}.{e.dst_port}")
        parts.append(f'<g class="edge" data-value="{html.escape(key)}" '
                     f'data-dst="{html.escape(e.dst + "." + e.dst_port)}">'
                     f'<title>{title}</title><path class="hit" d="{d}"/>'
                     f'<path class="line" d="{d}" marker-end="url(#arrow)"/></g>')
    for nid in graph.order:
        x, y = pos[nid]
        node = graph.nodes[nid]
        t = timing.get(nid)
        sub = f"{node.cls.name}" + (f" · {t['mean_ms']:.2f} ms" if t else "")
        heat = min(1.0, t["share"]) if t else 0.0
        fill = f"rgba(230,85,13,{0.08 + 0.6 * heat:.2f})" if t else "#f4f6fa"
        parts.append(f'<g class="cell" data-cell="{html.escape(nid)}">'
                     f'<title>{html.escape(nid)}: {html.escape(node.cls.summary())}</title>'
                     f'<rect x="{x:.1f}" y="{y:.1f}" width="{BOX_W}" height="{BOX_H}" '
                     f'rx="6" fill="{fill}"/>'
                     f'<text x="{x + 8:.1f}" y="{y + 19:.1f}" class="id">{html.escape(nid)}'
                     f'</text><text x="{x + 8:.1f}" y="{y + 36:.1f}" class="sub">'
                     f'{html.escape(sub)}</text></g>')
    parts.append("</svg>")
    return "".join(parts)


def _cells_info(graph: Graph, timing: dict[str, dict[str, Any]]) -> dict[str, Any]:
    info = {}
    for nid in graph.order:
        node = graph.nodes[nid]
        try:
            params = node.params.model_dump(mode="json")
        except Exception:  # unvalidated params of a broken cell still show
            params = {}
        info[nid] = {
            "type": node.cls.name, "summary": node.cls.summary(), "params": params,
            "inputs": [{"name": p.name, "type": type_name(p.type), "doc": p.doc}
                       for p in node.cls.inputs],
            "outputs": [{"name": p.name, "type": type_name(p.type), "doc": p.doc}
                        for p in node.cls.outputs],
            "timing": timing.get(nid)}
    return info


def record_run(graph: Graph, frames: int, out_dir: Path | None = None
               ) -> tuple[dict[str, list[Any]], dict[str, Any]]:
    """Run ``graph`` for ``frames`` frames keeping every output: {"cell.port": [per frame
    preview]} and the run's stats."""
    from graphkit.cell import RunContext
    from graphkit.preview import preview
    from graphkit.schedulers import ABSENT, SequentialScheduler
    ports = [f"{nid}.{p.name}" for nid in graph.order for p in graph.nodes[nid].cls.outputs]
    with tempfile.TemporaryDirectory() as tmp:
        context = RunContext(out_dir or tmp, graph.name)
        result = SequentialScheduler(on_error="skip").run(graph, frames=frames,
                                                          context=context, collect=ports)
    values = {name: [None if v is ABSENT else preview(v) for v in result.collected[name]]
              for name in ports}
    stats = result.stats.as_dict()
    stats["failures"] = [str(f) for f in result.failures]
    stats["iterations"] = result.iterations
    return values, stats


def build_html(graph: Graph, values: dict[str, list[Any]] | None = None,
               stats: dict[str, Any] | None = None, source: str = "") -> str:
    """The report page as one string (scripts, styles and data inlined)."""
    timing = {c["cell"]: c for c in (stats or {}).get("cells", [])}
    pos = layout(graph)
    data = {"graph": graph.name, "source": source, "cells": _cells_info(graph, timing),
            "values": values or {}, "frames": (stats or {}).get("iterations", 0),
            "stats": stats, "types": {f"{e.src}.{e.src_port}": type_name(
                graph.nodes[e.src].cls.output_port(e.src_port).type) for e in graph.edges}}
    assets = resources.files("graphkit") / "report_assets"
    plotly_js = _plotly_js()
    text = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    doc = html.escape(getattr(graph, "doc", "") or "")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'>"
            f"<title>graphkit · {html.escape(graph.name)}</title>"
            f"<style>{(assets / 'report.css').read_text()}</style></head><body>"
            f"<header><h1>{html.escape(graph.name)}</h1><p class='src'>"
            f"{html.escape(source)}</p><p class='doc'>{doc}</p><p id='runinfo'></p>"
            f"</header><main><section id='left'>{_svg(graph, pos, timing)}"
            f"<div id='timing'></div></section><aside id='panel'><p class='hint'>"
            f"Click a cell for its params and timing, an edge for the data it carried."
            f"</p></aside></main>"
            f"<script id='data' type='application/json'>{text}</script>"
            f"<script>{plotly_js}</script>"
            f"<script>{(assets / 'report.js').read_text()}</script></body></html>")


def _plotly_js() -> str:
    import plotly
    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return path.read_text(encoding="utf-8").replace("</script", "<\\/script")


def write_report(graph: Graph, path: str | Path, *, run: bool = False, frames: int = 5,
                 source: str = "", out_dir: Path | None = None) -> Path:
    from graphkit.atomic import atomic_write_text
    values = stats = None
    if run:
        values, stats = record_run(graph, frames, out_dir)
    atomic_write_text(path, build_html(graph, values, stats, source))
    return Path(path)
