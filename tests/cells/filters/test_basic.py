"""Filters keep organization (NaN for removed points) and remove what they promise."""

import numpy as np
import pydantic
import pytest

from cells.filters.basic import (
    CropBox,
    OrganizedDownsample,
    PassThrough,
    RadiusOutlierRemoval,
    StatisticalOutlierRemoval,
    VoxelGrid,
)
from cells.types import Intrinsics, PointCloud, RGBDFrame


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


def _frame(pose):
    k = Intrinsics(30, 20, 30.0, 30.0, 14.5, 9.5)
    return RGBDFrame(np.ones((20, 30), np.float32), k, pose=pose)


def test_crop_box_in_the_world_frame_uses_the_camera_pose():
    cloud = _grid()  # x 0–0.29, y 0–0.19 m, 1 m in front of the camera
    down = np.eye(4)  # a camera 1.2 m up looking down: world z = 1.2 − camera z
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])
    down[2, 3] = 1.2
    box = CropBox(min=[0.045, -0.105, 0.1], max=[0.105, 0.0, 0.3])  # between grid lines
    out = box.process(cloud=cloud, frame=_frame(down))["cloud"]
    assert out.shape == (20, 30)
    kept = np.isfinite(out.points).all(-1)
    x, y = cloud.points[..., 0], cloud.points[..., 1]
    expected = (x > 0.045) & (x < 0.105) & (y < 0.105)
    assert kept.sum() == 6 * 11 and np.array_equal(kept, expected)
    below = CropBox(min=[-1, -1, 0.3], max=[1, 1, 1])  # the grid is 0.2 m up
    assert not np.isfinite(below.process(cloud=cloud, frame=_frame(down))["cloud"]
                           .points).any()


def test_crop_box_in_the_camera_frame_and_without_a_pose():
    cloud = _grid()
    camera = CropBox(min=[0, 0, 0.9], max=[0.095, 1, 1.1], frame="camera")
    out = camera.process(cloud=cloud, frame=None)["cloud"]
    assert np.isfinite(out.points[:, :10]).all() and np.isnan(out.points[:, 10:]).all()
    world = CropBox(min=[0, 0, 0], max=[0.01, 0.01, 0.01])
    with pytest.warns(UserWarning, match="no camera pose: nothing cropped"):
        assert world.process(cloud=cloud, frame=_frame(None))["cloud"] is cloud
    unorganized = PointCloud(cloud.points.reshape(-1, 3))
    assert len(camera.process(cloud=unorganized, frame=None)["cloud"]) == 200


def test_crop_box_rejects_inverted_corners():
    with pytest.raises(pydantic.ValidationError, match="must not exceed max"):
        CropBox(min=[0, 0, 1], max=[1, 1, 0])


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
