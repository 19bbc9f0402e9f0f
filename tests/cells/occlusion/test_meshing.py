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


def _sphere(resolution: int = 10) -> tuple[Mesh, np.ndarray]:
    """A closed sphere mesh (5 cm) and its vertices as the points it was built from."""
    m = o3d.geometry.TriangleMesh.create_sphere(0.05, resolution=resolution)
    v, f = np.asarray(m.vertices), np.asarray(m.triangles)
    return Mesh(v, f), v.copy()


def test_a_valid_mesh_loses_nan_vertices_degenerate_and_duplicate_triangles():
    from cells.occlusion.meshing import valid_mesh
    mesh, points = _sphere()
    v = np.vstack([mesh.vertices, [[np.nan, 0.0, 0.0]]])
    bad = np.array([[len(v) - 1, 0, 1],  # a NaN vertex
                    [0, 0, 1],  # degenerate: a repeated vertex
                    mesh.triangles[0], mesh.triangles[0]])  # duplicates
    out = valid_mesh(Mesh(v, np.vstack([mesh.triangles, bad])), points, 0.01)
    assert np.isfinite(out.vertices).all()
    tri = np.sort(out.triangles, axis=1)
    assert len(np.unique(tri, axis=0)) == len(tri) == len(mesh.triangles)
    assert (np.ptp(out.triangles, axis=1) > 0).all()


def test_a_valid_mesh_keeps_no_surface_its_points_do_not_support():
    from cells.occlusion.meshing import valid_mesh
    mesh, points = _sphere(20)
    lower = points[points[:, 2] < 0]  # the points saw the lower half only
    out = valid_mesh(mesh, lower, 0.005)
    assert out.vertices[:, 2].max() < 0.005 + 1e-9
    assert valid_mesh(mesh, points[:3], 0.001) is None  # nothing left: no mesh


def test_a_closed_valid_mesh_faces_outwards_consistently():
    from cells.occlusion.meshing import valid_mesh
    mesh, points = _sphere()
    tri = mesh.triangles.copy()
    tri[::3] = tri[::3, ::-1]  # a third of the triangles flipped
    out = valid_mesh(Mesh(mesh.vertices, tri), points, 0.01)
    v, t = out.vertices, out.triangles
    normal = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    centre = v[t].mean(axis=1)
    assert (np.einsum("ij,ij->i", normal, centre) > 0).all()  # all outwards


def test_an_object_too_small_or_flat_to_mesh_is_left_without_a_mesh():
    from cells.types import PointCloud
    h = w = 30
    cloud = np.full((h, w, 3), np.nan, np.float32)
    line = np.column_stack([np.linspace(0, 0.1, 200), np.zeros(200), np.ones(200)])
    cloud.reshape(-1, 3)[:200] = line  # collinear points: no surface
    labels = np.zeros((h, w), np.int64)
    labels.reshape(-1)[:200] = 2
    with pytest.warns(UserWarning, match="its points are written without a mesh"):
        out = MeshObjects().process(PointCloud(cloud), labels, None)["meshes"]
    assert out == []


def test_every_mesh_written_on_the_wide_family_is_finite_and_valid(tmp_path):
    from cells.io.ply import read_ply
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import SequentialScheduler
    from tests.conftest import REPO
    graph = load_graph(REPO / "graphs" / "occlusion_repair.yaml", overrides=[
        "tabletop/kinect.family=occlusion_wide", "tabletop/kinect.scenes=2"])
    SequentialScheduler().run(graph, context=RunContext(tmp_path, graph.name))
    written = sorted(tmp_path.rglob("*_mesh.ply"))
    assert written  # every object of two scenes meshed or written as points
    for path in written:
        mesh = read_ply(path)
        assert np.isfinite(mesh.vertices).all(), path.name
        tri = np.sort(mesh.triangles, axis=1)
        assert (np.diff(tri, axis=1) > 0).all(), path.name  # no repeated vertex
        assert len(np.unique(tri, axis=0)) == len(tri), path.name  # no duplicate
