"""Hostile and degenerate frames through every shipped pipeline: an empty result with a
warning, never a crash; outputs written, exit code 0."""

import json

import numpy as np
import pytest

from cells.io.pcd import read_pcd, write_pcd
from cells.types import PointCloud
from graphkit.cli import main
from tests.conftest import REPO

KINECT_GRAPHS = [p for p in sorted((REPO / "graphs").glob("*.yaml"))
                 if "KinectSource" in p.read_text()]


def _frames(tmp_path):
    rng = np.random.default_rng(0)
    h, w = 480, 640
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    flat = np.stack([(xs - 320) / 580, (ys - 240) / 580, np.ones((h, w), np.float32)], -1)
    nan = np.full((h, w, 3), np.nan, np.float32)
    noise = rng.normal(size=(h, w, 3)).astype(np.float32)
    inf = flat.copy()
    inf[::7, ::5] = np.inf
    big = np.stack([(np.mgrid[0:960, 0:1280][1] - 640) / 1160,
                    (np.mgrid[0:960, 0:1280][0] - 480) / 1160,
                    np.ones((960, 1280))], -1).astype(np.float32)
    cases = {"empty": PointCloud(np.zeros((0, 3), np.float32)),
             "all_nan": PointCloud(nan), "one_point": PointCloud(np.ones((1, 3))),
             "no_plane": PointCloud(noise), "bare_wall": PointCloud(flat),
             "non_finite": PointCloud(inf), "large_1280x960": PointCloud(big)}
    return {name: write_pcd(tmp_path / f"{name}.pcd", c) for name, c in cases.items()}


@pytest.mark.parametrize("graph", KINECT_GRAPHS, ids=lambda p: p.name)
def test_degenerate_frames_give_empty_results_not_crashes(graph, tmp_path, capsys):
    files = _frames(tmp_path)
    stats = tmp_path / "stats.json"
    code = main(["run", str(graph), "--out", str(tmp_path / "out"), "--stats", str(stats),
                 "--set", "kinect.backend=pcd",
                 "--set", "kinect.path=" + json.dumps([str(f) for f in files.values()])])
    err = capsys.readouterr().err
    assert code == 0, err
    data = json.loads(stats.read_text())
    assert data["frames"] == len(files) and data["stopped_by"] == "end-of-stream"
    if graph.name == "tabletop.yaml":
        assert any("no support plane found" in w for w in data["warnings"])
        assert "warning: cell 'plane': no support plane found" in err
        written = sorted((tmp_path / "out" / "labels").iterdir())
        assert len(written) == len(files)
        for name, path in zip(files, written):
            labels = read_pcd(path).labels
            assert labels.size == len(read_pcd(files[name]))
            if name != "bare_wall":
                assert labels.max(initial=0) <= 1, name  # nothing recognized in junk
