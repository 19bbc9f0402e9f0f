"""The measured figures the docs cite live in docs/results/, one file per eval tool run
(``--results``): each says which tool, command, commit and date measured it, and some doc
links to it, so a figure can be traced and measured again."""

import json

from tests.conftest import REPO

RESULTS = sorted((REPO / "docs" / "results").glob("*.json"))
DOCS = "\n".join(p.read_text() for p in [REPO / "README.md", *(REPO / "docs").glob("*.md")])


def test_every_result_is_stamped_and_cited():
    assert RESULTS, "no docs/results/*.json: run the eval tools with --results"
    for path in RESULTS:
        record = json.loads(path.read_text())
        assert set(record) >= {"tool", "command", "commit", "date", "results"}, path.name
        assert record["command"].startswith("python tools/"), path.name
        assert record["commit"] and not record["commit"].endswith("+changes"), \
            f"{path.name}: measured on uncommitted code"
        assert f"results/{path.name}" in DOCS, f"no doc links to docs/results/{path.name}"
