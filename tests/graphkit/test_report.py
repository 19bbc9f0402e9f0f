"""The HTML report: self-contained, every cell, timings after a run, data previews."""

import json
import re

import numpy as np

from graphkit import GraphBuilder
from graphkit.cli import main
from graphkit.preview import image_preview, points_preview, preview
from graphkit.report import build_html, layout, record_run
from graphkit.testing import AddOne, Source, Sum2
from tests.conftest import REPO


def _diamond():
    return (GraphBuilder("diamond").add("src", Source, count=3).add("left", AddOne)
            .add("right", AddOne).add("join", Sum2, discard=["y"])
            .connect("src.value", "left.x", "right.x")
            .connect("left.y", "join.a").connect("right.y", "join.b").build())


def _data(page):
    blob = re.search(r"<script id='data' type='application/json'>(.*?)</script>", page, re.DOTALL)
    return json.loads(blob.group(1).replace("<\\/", "</"))


def test_layout_puts_every_cell_below_its_inputs():
    graph = _diamond()
    pos = layout(graph)
    for e in graph.edges:
        assert pos[e.src][1] < pos[e.dst][1]
    assert pos["left"][1] == pos["right"][1] and pos["left"][0] != pos["right"][0]


def test_page_is_self_contained_and_lists_every_cell():
    page = build_html(_diamond())
    assert "<script src" not in page and "<link" not in page  # nothing fetched online
    assert "Plotly" in page
    for cell in ("src", "left", "right", "join"):
        assert f'data-cell="{cell}"' in page
    assert page.count('class="edge"') == 4


def test_run_records_previews_and_timings_per_frame():
    values, stats = record_run(_diamond(), frames=3)
    assert [v["text"] for v in values["join.y"]] == ["2", "4", "6"]
    page = build_html(_diamond(), values, stats)
    data = _data(page)
    assert data["frames"] == 3 and data["cells"]["join"]["timing"]["calls"] == 3
    assert "ms</text>" in page  # mean time written on each box


def test_previews_by_kind():
    labels = np.array([[0, 1], [2, 3]], np.uint32)
    assert image_preview(labels)["what"] == "labels"
    depth = np.array([[1.0, np.nan], [2.0, 3.0]], np.float32)
    assert image_preview(depth)["what"] == "depth"
    pts = points_preview(np.random.default_rng(0).random((9000, 3)))
    assert len(pts["x"]) == 4000 and pts["n"] == 9000
    assert preview({"F": 0.5})["kind"] == "text"
    from cells.types import PointCloud
    cloud = PointCloud(np.zeros((4, 4, 3), np.float32), labels=np.full((4, 4), 2, np.uint32))
    p = preview(cloud)
    assert p["kind"] == "points" and p["color"][0] == "rgb(230,25,75)"


def test_cli_html_and_argument_errors(tmp_path, capsys):
    hello = str(REPO / "graphs" / "hello.yaml")
    out = tmp_path / "r.html"
    assert main(["viz", hello, "--html", str(out), "--run", "--frames", "2"]) == 0
    assert _data(out.read_text())["frames"] == 2
    assert main(["viz", hello]) == 2
    assert "--html report.html" in capsys.readouterr().err
    assert main(["viz", hello, "-o", str(tmp_path / "g.dot"), "--run"]) == 2
