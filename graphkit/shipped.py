"""Graph files shipped by installed packages, found by name: ``graphkit run tabletop``.

A package offers its graphs through the ``graphkit.graphs`` entry-point group; each entry
names a package whose folder holds ``NAME.yaml`` files (the cell library's is
``cells.graphs``, the checkout's ``graphs/`` folder). A path that exists always wins.
"""

from __future__ import annotations

from importlib import import_module, resources
from importlib.metadata import entry_points
from pathlib import Path

from graphkit.errors import UsageError, did_you_mean

ENTRY_POINT_GROUP = "graphkit.graphs"


def shipped_graphs() -> dict[str, Path]:
    """Name → file of every shipped graph (the first package to offer a name keeps it)."""
    out: dict[str, Path] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            folder = resources.files(import_module(ep.value))
        except (ImportError, TypeError):
            continue
        for item in sorted(folder.iterdir(), key=lambda i: i.name):
            if item.name.endswith(".yaml"):
                out.setdefault(item.name[:-5], Path(str(item)))
    return out


def resolve_graph(text: str) -> str:
    """``text`` when it is an existing file or looks like a path; else the shipped graph
    of that name (``tabletop`` or ``tabletop.yaml``). An unknown name is a ``UsageError``
    listing the shipped ones."""
    if Path(text).exists() or "/" in text or "\\" in text:
        return text
    name = text.removesuffix(".yaml")
    graphs = shipped_graphs()
    if name in graphs:
        return str(graphs[name])
    raise UsageError(f"graph file '{text}' does not exist, and no shipped graph is named "
                     f"'{name}'{did_you_mean(name, graphs)} (shipped: "
                     f"{', '.join(graphs) or 'none'})")
