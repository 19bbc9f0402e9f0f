"""Draw a graph: Graphviz DOT text, and SVG through the ``dot`` program when installed."""

from __future__ import annotations

import html
import shutil
import subprocess
from pathlib import Path

from graphkit.errors import GraphkitError
from graphkit.graph import Graph
from graphkit.ports import type_name


class MissingToolError(GraphkitError):
    """An external program graphkit needs for this command is not installed."""


def _port_cells(ports: list[str]) -> str:
    return "".join(f'<TD PORT="{html.escape(p)}">{html.escape(p)}</TD>' for p in ports)


def to_dot(graph: Graph) -> str:
    """DOT text: one box per cell with its input ports above and output ports below;
    edges labelled with the type they carry; cluster boxes for sub-graphs."""
    lines = [f'digraph "{graph.name}" {{', "  rankdir=TB;",
             '  node [shape=plain, fontname="Helvetica", fontsize=10];',
             '  edge [fontname="Helvetica", fontsize=8, color="#555555"];']
    clusters: dict[str, list[str]] = {}
    for nid in graph.nodes:
        if "/" in nid:
            clusters.setdefault(nid.rsplit("/", 1)[0], []).append(nid)
    for nid, node in graph.nodes.items():
        ins = [p.name for p in node.cls.inputs]
        outs = [p.name for p in node.cls.outputs]
        width = max(len(ins), len(outs), 1)
        rows = []
        if ins:
            rows.append(f'<TR>{_port_cells(ins)}</TR>')
        params = ", ".join(f"{k}={v!r}" for k, v in node.params.model_dump().items())
        if len(params) > 60:
            params = params[:57] + "..."
        title = (f'<B>{html.escape(nid)}</B><BR/><FONT POINT-SIZE="8">'
                 f'{html.escape(node.cls.name)}</FONT>')
        if params:
            title += f'<BR/><FONT POINT-SIZE="7">{html.escape(params)}</FONT>'
        rows.append(f'<TR><TD COLSPAN="{width}" BGCOLOR="#e8eef7">{title}</TD></TR>')
        if outs:
            rows.append(f'<TR>{_port_cells(outs)}</TR>')
        table = ('<<TABLE BORDER="0" CELLBORDER="1" CELLSPACING="0" CELLPADDING="3">'
                 + "".join(rows) + "</TABLE>>")
        lines.append(f'  "{nid}" [label={table}];')
    for prefix, members in clusters.items():
        lines.append(f'  subgraph "cluster_{prefix}" {{ label="{prefix}"; style=dashed; '
                     + " ".join(f'"{m}";' for m in members) + " }")
    for e in graph.edges:
        port = graph.nodes[e.src].cls.output_port(e.src_port)
        label = type_name(port.type) if port else ""
        lines.append(f'  "{e.src}":"{e.src_port}":s -> "{e.dst}":"{e.dst_port}":n '
                     f'[label="{html.escape(label)}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_viz(graph: Graph, out: str | Path) -> Path:
    """Write ``out`` as .dot (always possible) or .svg/.png/.pdf (needs Graphviz ``dot``)."""
    from graphkit.atomic import atomic_write_bytes, atomic_write_text

    out = Path(out)
    dot_text = to_dot(graph)
    fmt = out.suffix.lower().lstrip(".")
    if fmt in ("dot", "gv"):
        atomic_write_text(out, dot_text)
        return out
    if fmt not in ("svg", "png", "pdf"):
        raise GraphkitError(f"cannot write '{out}': use a .dot, .svg, .png or .pdf name")
    exe = shutil.which("dot")
    if exe is None:
        raise MissingToolError(f"writing '{out}' needs Graphviz's 'dot' program, which is "
                               "not installed (Debian: apt-get install graphviz); "
                               f"write '{out.with_suffix('.dot')}' instead")
    proc = subprocess.run([exe, f"-T{fmt}"], input=dot_text.encode(), capture_output=True,
                          check=False)
    if proc.returncode != 0:
        raise GraphkitError(f"dot failed: {proc.stderr.decode(errors='replace').strip()}")
    atomic_write_bytes(out, proc.stdout)
    return out
