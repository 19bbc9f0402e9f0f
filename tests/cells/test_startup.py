"""Loading a shipped graph stays light: Open3D (about a second and 170 MB) is imported by
the cells that use it when they run, not at load, so a bad input file is refused at once."""

import subprocess
import sys

from tests.conftest import REPO


def test_loading_every_shipped_graph_imports_no_open3d():
    code = ("import sys, pathlib\n"
            "from graphkit.build import is_subgraph, load_graph\n"
            "for path in sorted(pathlib.Path('graphs').glob('*.yaml')):\n"
            "    if not is_subgraph(path):\n"
            "        load_graph(path)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'open3d'))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"
