"""The HTML report of graphs/tabletop.yaml opened in headless Chromium, as a person would:
it loads offline, shows every cell and its timing, and renders a 3D preview of the
table-top clusters (checked in the DOM and in a screenshot)."""

import os
import shutil
import subprocess

import numpy as np
import pytest

from graphkit import load_graph
from graphkit.report import write_report
from tests.conftest import REPO

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    if os.environ.get("GRAPHKIT_REQUIRE_BROWSER"):
        raise RuntimeError("GRAPHKIT_REQUIRE_BROWSER is set but chromium is not installed")
    pytest.skip("headless Chromium is not installed (apt install chromium)",
                allow_module_level=True)

FLAGS = ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
         "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
         "--window-size=1400,1000", "--virtual-time-budget=15000",
         "--disable-background-networking", "--no-first-run"]


def _chromium(*args, cwd):
    done = subprocess.run([CHROMIUM, *FLAGS, *args], check=False, capture_output=True, text=True,
                          timeout=120, cwd=cwd)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    graph = load_graph(REPO / "graphs" / "tabletop.yaml")
    path = write_report(graph, folder / "tabletop.html", run=True, frames=5,
                        source="graphs/tabletop.yaml")
    return graph, path


def test_report_shows_cells_timings_and_3d_clusters(report):
    graph, path = report
    url = f"file://{path}#edge=labelled.cloud&frame=1"
    shot = path.parent / "shot.png"
    dom = _chromium("--dump-dom", f"--screenshot={shot}", url, cwd=path.parent)  # one load
    assert 'data-ready="1"' in dom  # the page's script ran to the end
    for cell in graph.nodes:
        assert f'data-cell="{cell}"' in dom
    table = dom[dom.index("timing-table"):]
    for cell in graph.nodes:
        assert f"<td>{cell}</td>" in table  # a timing row per cell
    assert "5 frame(s) run" in dom
    assert "js-plotly-plot" in dom and "gl-container" in dom  # the 3D scatter was drawn

    from PIL import Image
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    w = image.shape[1]
    graph_area = image[150:, : w // 2]
    plot_area = image[300:750, w - 560:]
    assert (np.abs(graph_area - 255).sum(axis=2) > 30).mean() > 0.03  # boxes and edges
    # cluster colours from the label palette (red, green, blue …) are on screen
    saturated = (plot_area.max(axis=2) - plot_area.min(axis=2)) > 80
    assert saturated.sum() > 200
