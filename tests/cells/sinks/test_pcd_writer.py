"""PcdWriter writes one PCD per frame inside the run folder."""

import numpy as np
import pytest

from cells.io.pcd import read_pcd
from cells.sinks.pcd_writer import PcdWriter
from cells.types import PointCloud
from graphkit import RunContext, UsageError


def test_writes_numbered_files_inside_the_run_folder(tmp_path):
    cell = PcdWriter(prefix="clouds/f_", encoding="binary")
    cell.context = RunContext(tmp_path)
    cell.start()
    cloud = PointCloud(np.zeros((2, 3, 3)), labels=np.ones((2, 3)))
    cell.process(cloud=cloud)
    cell.process(cloud=cloud)
    assert sorted(p.name for p in (tmp_path / "clouds").iterdir()) == ["f_000000.pcd",
                                                                       "f_000001.pcd"]
    assert read_pcd(tmp_path / "clouds" / "f_000001.pcd").shape == (2, 3)


def test_refuses_to_escape_the_run_folder(tmp_path):
    with pytest.raises(ValueError, match=r"must stay inside the run folder \(no '..'\)"):
        PcdWriter(prefix="../out")
    cell = PcdWriter(prefix=str(tmp_path / "abs_"))
    cell.context = RunContext(tmp_path / "run")
    cell.start()
    with pytest.raises(UsageError, match="is absolute; sinks write inside the run folder"):
        cell.process(cloud=PointCloud(np.zeros((1, 3))))
    cell.context = RunContext(tmp_path / "run", allow_outside=True)
    cell.process(cloud=PointCloud(np.zeros((1, 3))))
    assert (tmp_path / "abs_000000.pcd").exists()


def test_prefix_must_name_a_file():
    with pytest.raises(ValueError, match="must name a file prefix"):
        PcdWriter(prefix="clouds/")
