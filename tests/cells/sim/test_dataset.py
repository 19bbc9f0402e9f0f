"""make_dataset writes frames and truth that the dataset backend reads back exactly."""

import json
import sys

import numpy as np
import pytest

from cells.errors import DataError
from cells.sources.kinect import KinectSource
from graphkit import EndOfStream
from tests.conftest import REPO

sys.path.insert(0, str(REPO / "tools"))
from make_dataset import main as make_dataset_main


def test_dataset_round_trip(tmp_path, capsys):
    out = tmp_path / "ds"
    assert make_dataset_main(["tabletop", "3", str(out), "--seed", "4", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["count"] == 3 and summary["family"] == "tabletop"
    assert sorted(p.name for p in (out / "frames").iterdir()) == [
        "000000.pcd", "000001.pcd", "000002.pcd"]
    sim = KinectSource(seed=4, scenes=3)
    back = KinectSource(backend="dataset", path=str(out))
    sim.start()
    back.start()
    for _ in range(3):
        a, b = sim.process(), back.process()
        np.testing.assert_array_equal(a["cloud"].points, b["cloud"].points)
        np.testing.assert_array_equal(a["truth"].labels, b["truth"].labels)
        np.testing.assert_array_equal(a["cloud"].colors, b["cloud"].colors)
        assert [o.label for o in a["truth"].objects] == [o.label for o in b["truth"].objects]
        for x, y in zip(a["truth"].objects, b["truth"].objects):
            np.testing.assert_allclose(x.pose, y.pose)
            assert x.visible_fraction == pytest.approx(y.visible_fraction)
            assert len(x.mesh.vertices) == len(y.mesh.vertices)
        np.testing.assert_allclose(a["frame"].pose, b["frame"].pose)
    with pytest.raises(EndOfStream):
        back.process()


def test_not_a_dataset_folder(tmp_path):
    with pytest.raises(DataError, match=r"is not a dataset folder \(no dataset.json"):
        KinectSource(backend="dataset", path=str(tmp_path)).start()
