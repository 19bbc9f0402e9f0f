"""Coverage-guided fuzzing of the graph loader and the PCD reader with atheris.

Usage: ``python tools/fuzz_atheris.py graph|pcd [-atheris_runs=N] [corpus_dir]``
(needs ``pip install -e '.[fuzz]'``). Any exception other than the project's own clear
errors (GraphCheckError, PcdError) is a bug: atheris stops and writes the input that
caused it. The bounded hypothesis fuzz tests in tests/fuzz run the same properties in CI.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports():
    from cells.io.pcd import PcdError, read_pcd
    from graphkit import GraphCheckError, load_graph

TMP = Path(tempfile.mkdtemp(prefix="graphkit-fuzz-"))


def fuzz_graph(data: bytes) -> None:
    try:
        load_graph(TMP / "fuzz.yaml", text=data.decode("utf-8", errors="replace"))
    except GraphCheckError:
        pass


def fuzz_pcd(data: bytes) -> None:
    path = TMP / "fuzz.pcd"
    path.write_bytes(data)
    try:
        read_pcd(path)
    except PcdError:
        pass


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in ("graph", "pcd"):
        raise SystemExit(__doc__)
    target = fuzz_graph if sys.argv.pop(1) == "graph" else fuzz_pcd
    atheris.Setup(sys.argv, target)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
