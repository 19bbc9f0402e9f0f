"""Meshing objects, finding holes as boundary loops, filling them."""

import numpy as np
import pytest

from cells.o3d import open3d as o3d
from cells.occlusion.meshing import MeshObjects, boundary_loops, fill_holes
from cells.types import Mesh


def _open_sphere(resolution: int = 20) -> Mesh:
    """A sphere mesh with its top cap removed: one hole of 2·resolution edges."""
    m = o3d.geometry.TriangleMesh.create_sphere(0.05, resolution=resolution)
    v, f = np.asarray(m.vertices), np.asarray(m.triangles)
    ring = np.sort(np.unique(np.round(v[:, 2], 9)))[-2]
    cap = v[f][:, :, 2].min(axis=1) >= ring - 1e-9
    return Mesh(v, f[~cap])


def test_holes_are_boundary_loops_and_closed_meshes_have_none():
    mesh = _open_sphere(20)
    loops = boundary_loops(mesh.triangles)
    assert [len(loop) for loop in loops] == [40]
    ring = mesh.vertices[loops[0]]
    assert np.ptp(ring[:, 2]) < 1e-9  # the loop is the ring around the cut
    closed = o3d.geometry.TriangleMesh.create_sphere(0.05, resolution=20)
    assert boundary_loops(np.asarray(closed.triangles)) == []


def test_holes_up_to_the_limit_are_filled_and_faired():
    mesh = _open_sphere(20)
    assert boundary_loops(fill_holes(mesh, 40).triangles) == []
    assert [len(x) for x in boundary_loops(fill_holes(mesh, 39).triangles)] == [40]
    filled = fill_holes(mesh, 40)
    new = filled.vertices[len(mesh.vertices):]
    if len(new):  # refinement vertices lie near the sphere, not far inside it
        assert np.linalg.norm(new, axis=1).min() > 0.03


@pytest.mark.parametrize("method", ["poisson", "ball_pivoting", "marching_cubes"])
def test_every_method_meshes_an_object(method):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(3000, 3))
    pts = 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0, 0, 1.0]
    pts = pts[pts[:, 2] < 1.0]  # the half facing the camera
    h = w = 60
    cloud = np.full((h, w, 3), np.nan, np.float32)
    cloud.reshape(-1, 3)[:len(pts)] = pts
    labels = np.zeros((h, w), np.int64)
    labels.reshape(-1)[:len(pts)] = 2
    from cells.types import PointCloud
    out = MeshObjects(method=method).process(PointCloud(cloud), labels, None)["meshes"]
    assert len(out) == 1 and len(out[0].mesh.triangles) > 100
    v = out[0].mesh.vertices
    assert np.median(np.abs(np.linalg.norm(v - [0, 0, 1.0], axis=1) - 0.05)) < 0.01
    assert out[0].as_dict()["label"] == 2
