"""Data types: shapes and dtypes checked with precise messages; Open3D round trips."""

import numpy as np
import pytest

from cells.types import GroundTruth, Intrinsics, Mesh, PointCloud, RGBDFrame


def test_point_cloud_shapes_are_checked():
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\) or \(H, W, 3\); "
                                         r"got \(4, 2\)"):
        PointCloud(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"colors must have shape \(4, 3\) like points"):
        PointCloud(np.zeros((4, 3)), colors=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"labels must have shape \(2, 2\)"):
        PointCloud(np.zeros((2, 2, 3)), labels=np.zeros(4))
    with pytest.raises(ValueError, match="points must be numeric"):
        PointCloud(np.array([["a", "b", "c"]]))


def test_point_cloud_dtypes_are_normalized():
    c = PointCloud(np.zeros((2, 3), np.float64), labels=[1, 2])
    assert c.points.dtype == np.float32 and c.labels.dtype == np.uint32


def test_organized_cloud_views_and_selection():
    pts = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    pts[0, 0] = np.nan
    c = PointCloud(pts, labels=np.arange(6).reshape(2, 3))
    assert c.organized and c.shape == (2, 3) and len(c) == 6
    flat = c.flat()
    assert flat.points.base is not None  # a view, not a copy
    fin = c.finite()
    assert len(fin) == 5 and fin.labels.tolist() == [1, 2, 3, 4, 5]


def test_open3d_round_trip_keeps_colors_and_normals():
    rng = np.random.default_rng(0)
    c = PointCloud(rng.random((20, 3)), rng.integers(0, 256, (20, 3)), rng.random((20, 3)))
    back = PointCloud.from_open3d(c.to_open3d())
    np.testing.assert_allclose(back.points, c.points, rtol=1e-6)
    np.testing.assert_array_equal(back.colors, c.colors)
    np.testing.assert_allclose(back.normals, c.normals, rtol=1e-6)


def test_frame_back_projects_to_an_organized_cloud():
    k = Intrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    depth = np.full((3, 4), 2.0, np.float32)
    depth[0, 0] = np.nan
    cloud = RGBDFrame(depth, k).to_cloud()
    assert cloud.shape == (3, 4) and np.isnan(cloud.points[0, 0]).all()
    np.testing.assert_allclose(cloud.points[2, 3], [(3 - 1.5) / 2 * 2, (2 - 1) / 2 * 2, 2.0])
    with pytest.raises(ValueError, match=r"depth must have shape \(3, 4\) as the intrinsics"):
        RGBDFrame(np.zeros((4, 3)), k)


def test_mesh_checks_indices_and_transforms():
    with pytest.raises(ValueError, match="triangles index vertices that do not exist"):
        Mesh(np.zeros((3, 3)), [[0, 1, 3]])
    m = Mesh(np.eye(3), [[0, 1, 2]])
    t = np.eye(4)
    t[:3, 3] = (1, 0, 0)
    np.testing.assert_allclose(m.transformed(t).vertices[0], [2, 0, 0])
    assert len(Mesh.from_open3d(m.to_open3d()).triangles) == 1


def test_ground_truth_object_lookup():
    gt = GroundTruth(np.zeros((2, 2)))
    with pytest.raises(KeyError, match="no object with label 5"):
        gt.object(5)
