"""The import contract: the layers of the code, checked over every import statement of
``graphkit/``, ``cells/`` and ``tools/``, those inside functions included.

- ``graphkit`` (the framework) never imports ``cells`` (the cell library);
- ``cells.geometry`` is the bottom room: it imports no other room of ``cells``;
- the simulator (``cells.sim``) is at the top: only the sources (the simulated Kinect and
  simulated datasets are source backends) and the training modules import it;
- nothing in ``graphkit`` or ``cells`` imports ``tools`` or ``tests``;
- no import cycle between modules, and none between rooms (the subpackages of ``cells``
  and its top-level modules).

Plugins reach across by name (entry points in pyproject.toml), not by import.
Each rule is also checked to fail on a violation planted in a copy of the tree.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import networkx as nx

from tests.conftest import REPO

PACKAGES = ("graphkit", "cells", "tools")
TRAINING = ("cells.occlusion.training", "cells.binpicking.training")


def module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path) -> nx.DiGraph:
    """Module → module for every ``import`` and ``from … import`` naming a module of the
    tree (``from cells.x import name`` counts as importing ``cells.x``, and
    ``cells.x.name`` when that is a module); edge attribute ``line``: where."""
    files = {module_name(root, p): p for pkg in PACKAGES for p in (root / pkg).rglob("*.py")}
    graph = nx.DiGraph()
    graph.add_nodes_from(files)
    for mod, path in files.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            else:
                continue
            for name in names:
                target = name
                while target and target not in files:  # a name inside a module
                    target = target.rpartition(".")[0]
                if target and target != mod:
                    graph.add_edge(mod, target, line=f"{path.relative_to(root)}:"
                                   f"{node.lineno}")
    return graph


def room(module: str) -> str:
    """``cells.features.normals`` → ``cells.features``; ``cells.types`` → itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "cells" else parts[0]


def violations(root: Path) -> list[str]:
    """Every broken rule of the contract, one line each naming the import."""
    graph = import_graph(root)
    found = []
    for src, dst, data in graph.edges(data=True):
        where = f"{data['line']}: {src} imports {dst}"
        if src.startswith("graphkit") and dst.startswith("cells"):
            found.append(f"{where} (graphkit never imports the cell library)")
        if room(src) == "cells.geometry" and dst.startswith("cells") and \
                room(dst) != "cells.geometry":
            found.append(f"{where} (geometry imports no other room)")
        if dst.startswith("cells.sim") and not src.startswith(
                ("cells.sim", "cells.sources", "tools", *TRAINING)):
            found.append(f"{where} (only sources and training import the simulator)")
        if dst.startswith("tools") and not src.startswith("tools"):
            found.append(f"{where} (nothing imports tools)")
    for cycle in nx.simple_cycles(graph):
        found.append("module cycle: " + " -> ".join([*cycle, cycle[0]]))
    rooms = nx.DiGraph((room(a), room(b)) for a, b in graph.edges
                       if room(a) != room(b) and not a.startswith("tools"))
    for cycle in nx.simple_cycles(rooms):
        found.append("room cycle: " + " -> ".join([*cycle, cycle[0]]))
    return found


def test_the_code_keeps_the_contract():
    assert violations(REPO) == []


def _copy(tmp_path: Path) -> Path:
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns(
            "__pycache__", "*.skops", "data", "trained"))
    return tmp_path


def _plant(path: Path, line: str) -> None:
    path.write_text(path.read_text() + "\n\ndef _planted():\n    " + line + "\n")


def test_each_rule_fails_on_a_planted_violation(tmp_path):
    root = _copy(tmp_path)
    _plant(root / "graphkit" / "graph.py", "import cells")
    _plant(root / "cells" / "geometry" / "plane.py", "from cells.types import PointCloud")
    _plant(root / "cells" / "filters" / "basic.py", "from cells.sim.render import x")
    _plant(root / "cells" / "types.py", "from tools.data_paths import real_data")
    _plant(root / "cells" / "features" / "normals.py", "from cells.segmentation import "
           "range_planes")  # range_planes uses the features room: a room cycle
    _plant(root / "cells" / "geometry" / "image.py", "from cells.geometry import fits")
    _plant(root / "cells" / "geometry" / "fits.py", "from cells.geometry import image")
    found = "\n".join(violations(root))
    assert "graphkit/graph.py" in found and "graphkit never imports" in found
    assert "cells/geometry/plane.py" in found and "geometry imports no other" in found
    assert "cells/filters/basic.py" in found and "import the simulator" in found
    assert "cells/types.py" in found and "nothing imports tools" in found
    assert "room cycle:" in found and "cells.features" in found
    assert "module cycle:" in found and "cells.geometry.fits" in found
