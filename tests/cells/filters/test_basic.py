"""Filters keep organization (NaN for removed points) and remove what they promise."""

import numpy as np
import pydantic
import pytest

from cells.filters.basic import (
    OrganizedDownsample,
    PassThrough,
    RadiusOutlierRemoval,
    StatisticalOutlierRemoval,
    VoxelGrid,
)
from cells.types import PointCloud


def _grid(h=20, w=30, z=1.0):
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32) * 0.01
    return PointCloud(np.stack([xs, ys, np.full_like(xs, z)], -1))


def test_passthrough_keeps_organization():
    cloud = _grid()
    cloud.points[0, :5, 2] = 5.0
    out = PassThrough(axis="z", min=0.5, max=2.0).process(cloud=cloud)["cloud"]
    assert out.shape == (20, 30)
    assert np.isnan(out.points[0, :5]).all() and np.isfinite(out.points[1:]).all()


def test_passthrough_rejects_inverted_limits():
    with pytest.raises(pydantic.ValidationError, match="min must not exceed max"):
        PassThrough(min=2, max=1)


def test_organized_downsample_halves_the_image():
    out = OrganizedDownsample(stride=2).process(cloud=_grid())["cloud"]
    assert out.shape == (10, 15)
    np.testing.assert_array_equal(out.points[1, 1], _grid().points[2, 2])


def test_voxel_grid_merges_points_in_a_voxel():
    cloud = PointCloud(np.array([[0.001, 0, 1], [0.002, 0, 1], [0.5, 0, 1]], np.float32))
    out = VoxelGrid(leaf=0.01).process(cloud=cloud)["cloud"]
    assert len(out) == 2


def test_outlier_removal_drops_isolated_points():
    cloud = _grid()
    cloud.points[10, 10] = (3.0, 3.0, 3.0)
    for cell in (StatisticalOutlierRemoval(k=8, std_ratio=1.0),
                 RadiusOutlierRemoval(radius=0.05, min_neighbors=3)):
        out = cell.process(cloud=cloud)["cloud"]
        assert out.shape == cloud.shape
        assert np.isnan(out.points[10, 10]).all()
        assert np.isfinite(out.points[5, 5]).all()
