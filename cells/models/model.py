"""A recognition model: a surface sampled as points with normals, in the object frame.

Models come from CAD meshes (STL, OBJ, PLY; any unit), from point clouds (PCD, PLY), or
from the simulator's part shapes. Surfaces are sampled at the sensor's resolution
(Poisson-disk sampling of the mesh, Open3D) so model and scene keypoints and descriptors
see the same density.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cells.types import Mesh

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


@dataclass(eq=False)
class Model:
    """name; points and unit normals (M, 3) in metres, object frame; diameter (m), the
    largest distance between two points; symmetric: pose errors are judged with ADD-S."""

    name: str
    points: np.ndarray
    normals: np.ndarray
    diameter: float = 0.0
    symmetric: bool = False
    source: str = ""
    mesh: Mesh | None = field(default=None, repr=False)  # the surface sampled, if a mesh
    cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, np.float64).reshape(-1, 3)
        self.normals = np.asarray(self.normals, np.float64).reshape(-1, 3)
        if len(self.points) != len(self.normals):
            raise ValueError(f"model '{self.name}': {len(self.points)} points but "
                             f"{len(self.normals)} normals")
        if not self.diameter and len(self.points):
            self.diameter = diameter(self.points)


MAX_EXACT = 3000  # hull vertices compared pairwise (72 MB of distances)


def diameter(points: np.ndarray) -> float:
    """Largest distance between two points (over the convex hull's vertices; of a hull
    of more than ``MAX_EXACT`` vertices, over every k-th of them)."""
    from scipy.spatial import ConvexHull, QhullError
    pts = np.asarray(points, np.float64)
    if len(pts) < 4:
        return float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    try:
        pts = pts[ConvexHull(pts).vertices]
    except QhullError:
        pass
    if len(pts) > MAX_EXACT:  # memory bound: every k-th hull vertex (a lower bound)
        pts = pts[:: -(-len(pts) // MAX_EXACT)]
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    return float(d.max())


def sample_mesh(mesh: Any, resolution: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals spread over an Open3D triangle mesh about ``resolution`` apart."""
    from cells.o3d import open3d as o3d
    area = mesh.get_surface_area()
    n = max(200, int(area / (resolution ** 2 * 0.866)))
    o3d.utility.random.seed(seed)
    # triangle normals only: with vertex normals Open3D would interpolate them across
    # each face, bending the normals of flat faces towards their corners
    mesh.vertex_normals = o3d.utility.Vector3dVector(np.zeros((0, 3)))
    mesh.compute_triangle_normals()
    pcd = mesh.sample_points_poisson_disk(n, init_factor=3)
    normals = np.asarray(pcd.normals)
    if len(normals) != len(pcd.points):  # Open3D 0.20 gives none: look the faces up
        normals = _face_normals(mesh, np.asarray(pcd.points))
    return np.asarray(pcd.points), normals


def _face_normals(mesh: Any, points: np.ndarray) -> np.ndarray:
    """(N, 3) unit normal of the triangle each point (N, 3) lies on: the closest
    triangle's (Open3D's RaycastingScene). The nearest triangle *centre* is not it: a box
    face of two long triangles has a side's centres nearer to many of its points."""
    from cells.o3d import open3d as o3d
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    closest = scene.compute_closest_points(
        o3d.core.Tensor(np.asarray(points, np.float32)))
    normals = closest["primitive_normals"].numpy().astype(np.float64)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def load_model_file(name: str, path: str | Path, units: str = "m",
                    resolution: float = 0.003, symmetric: bool = False) -> Model:
    """A model from a mesh (STL/OBJ/PLY with triangles) or a point cloud (PCD, PLY).
    ``units`` of the file (m, cm, mm, in); point clouds are thinned to ``resolution`` and
    get normals from 15 neighbours, pointing away from the centroid."""
    path = Path(path)
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    scale = UNITS[units]
    suffix = path.suffix.lower()
    ply = None
    if suffix == ".ply":
        from cells.io.ply import read_ply
        ply = read_ply(path)
    from cells.o3d import open3d as o3d
    mesh = None
    if ply is not None and len(ply.triangles):
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(ply.vertices),
                                         o3d.utility.Vector3iVector(ply.triangles))
        _check_mesh(mesh, path)
    elif suffix in (".stl", ".obj", ".off", ".gltf", ".glb"):
        mesh = o3d.io.read_triangle_mesh(str(path))
        if len(mesh.triangles) == 0:
            mesh = None
        else:
            _check_mesh(mesh, path)
    if mesh is not None:
        mesh.scale(scale, center=(0, 0, 0))
        samples = mesh.get_surface_area() / (resolution ** 2 * 0.866)
        if not samples <= MAX_POINTS:
            raise ValueError(f"{path}: its surface of {mesh.get_surface_area():.4g} m² "
                             f"would take {samples:.3g} points at resolution {resolution} m, "
                             f"more than {MAX_POINTS} (the right --units, or a coarser "
                             f"--resolution?)")
        points, normals = sample_mesh(mesh, resolution)
    else:
        if suffix == ".pcd":
            from cells.io.pcd import read_pcd
            pts = read_pcd(path).finite().points.reshape(-1, 3).astype(np.float64)
        elif ply is not None:
            pts = ply.vertices[np.isfinite(ply.vertices).all(axis=1)]
        else:
            pts = np.asarray(o3d.io.read_point_cloud(str(path)).points)
        if len(pts) == 0:
            raise ValueError(f"{path}: no points")
        span = float(np.ptp(pts * scale, axis=0).max())
        if not span / resolution <= MAX_SPAN_STEPS:
            raise ValueError(f"{path}: spans {span:.4g} m, more than {MAX_SPAN_STEPS} "
                             f"steps of the resolution {resolution} m (the right --units?)")
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts * scale))
        pcd = pcd.voxel_down_sample(resolution)
        if len(pcd.points) > MAX_POINTS:
            raise ValueError(f"{path}: keeps {len(pcd.points)} points at resolution "
                             f"{resolution} m, more than {MAX_POINTS} (a coarser "
                             f"--resolution?)")
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(15))
        points, normals = np.asarray(pcd.points), np.asarray(pcd.normals)
        outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0
        normals[outward] *= -1
    surface = None if mesh is None else Mesh(np.asarray(mesh.vertices),
                                             np.asarray(mesh.triangles))
    model = Model(name, points, normals, symmetric=symmetric, source=str(path),
                  mesh=surface)
    _check_usable(model, path, resolution)
    return model


MIN_POINTS = 10
MAX_POINTS = 1_000_000  # a part at the sensor's resolution has some 10^4
MAX_SPAN_STEPS = 100_000  # extent / resolution of a point-cloud model


def _check_mesh(mesh: Any, path: Path) -> None:
    """Refuse a mesh whose faces name vertices it does not have, or whose vertices are
    not finite (readers pass such files on; sampling them would read past the arrays)."""
    from cells.errors import DataError
    triangles, vertices = np.asarray(mesh.triangles), np.asarray(mesh.vertices)
    if triangles.min() < 0 or triangles.max() >= len(vertices):
        raise DataError(f"{path}: a face names vertex {int(triangles.max())} "
                        f"(or {int(triangles.min())}); the file has {len(vertices)} "
                        f"vertices")
    if not np.isfinite(vertices).all():
        raise DataError(f"{path}: has non-finite vertex coordinates")


def _check_usable(model: Model, path: Path, resolution: float) -> None:
    """Refuse a model that recognition cannot use: too few points, or no extent."""
    if len(model.points) < MIN_POINTS:
        raise ValueError(f"{path}: gives only {len(model.points)} model point(s) at "
                         f"resolution {resolution} m; a model needs at least {MIN_POINTS} "
                         f"(a finer --resolution, or the right --units?)")
    if not np.isfinite(model.points).all():
        raise ValueError(f"{path}: has non-finite coordinates")
    if model.diameter < 2 * resolution:
        raise ValueError(f"{path}: spans {model.diameter:.4g} m, less than twice the "
                         f"resolution {resolution} m: no extent to recognize (the right "
                         f"--units?)")
