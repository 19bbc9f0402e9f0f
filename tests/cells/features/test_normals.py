"""Normals of constructed surfaces point the right way."""

import numpy as np
import pytest

from cells.features.normals import Normals, OrganizedNormals
from cells.types import Intrinsics, PointCloud, RGBDFrame


def _tilted_plane(angle_deg=30.0):
    """Organized cloud of the plane z = 1 + tan(a)·y seen by a 64×48 pinhole camera."""
    k = Intrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
    rays = k.pixel_rays()
    t = np.tan(np.radians(angle_deg))
    depth = 1.0 / (1.0 - t * rays[..., 1])
    return RGBDFrame(depth.astype(np.float32), k).to_cloud(), t


@pytest.mark.parametrize("cell", [OrganizedNormals(step=2, smooth=1), Normals(k=12)])
def test_normals_of_a_tilted_plane(cell):
    cloud, t = _tilted_plane()
    n = cell.process(cloud=cloud)["cloud"].normals
    expected = np.array([0.0, t, -1.0]) / np.hypot(t, 1.0)  # facing the camera
    inner = n[8:-8, 8:-8].reshape(-1, 3)
    assert np.abs(inner @ expected).min() > 0.995
    assert (inner @ expected > 0).all()


def test_organized_normals_warn_on_unorganized_clouds(tmp_path):
    from graphkit import RunContext
    cell = OrganizedNormals()
    cell.context, cell.node_id = RunContext(tmp_path), "normals"
    out = cell.process(cloud=PointCloud(np.zeros((5, 3))))["cloud"]
    assert np.isnan(out.normals).all()
    assert any("needs an organized cloud" in w for w in cell.context.warning_lines())


def test_normals_undefined_across_depth_jumps():
    cloud, _ = _tilted_plane(0.0)
    cloud.points[:, 32:, 2] = 2.0
    n = OrganizedNormals(step=1, smooth=0).process(cloud=cloud)["cloud"].normals
    assert np.isnan(n[20, 31:33]).all() and np.isfinite(n[20, 10]).all()
