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
    cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, np.float64).reshape(-1, 3)
        self.normals = np.asarray(self.normals, np.float64).reshape(-1, 3)
        if len(self.points) != len(self.normals):
            raise ValueError(f"model '{self.name}': {len(self.points)} points but "
                             f"{len(self.normals)} normals")
        if not self.diameter and len(self.points):
            self.diameter = diameter(self.points)


def diameter(points: np.ndarray) -> float:
    """Largest distance between two points (over the convex hull's vertices)."""
    from scipy.spatial import ConvexHull, QhullError
    pts = np.asarray(points, np.float64)
    if len(pts) < 4:
        return float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    try:
        pts = pts[ConvexHull(pts).vertices]
    except QhullError:
        pass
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
    from cells.o3d import open3d as o3d
    path = Path(path)
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    scale = UNITS[units]
    suffix = path.suffix.lower()
    mesh = None
    if suffix in (".stl", ".obj", ".ply", ".off", ".gltf", ".glb"):
        mesh = o3d.io.read_triangle_mesh(str(path))
        if len(mesh.triangles) == 0:
            mesh = None
    if mesh is not None:
        mesh.scale(scale, center=(0, 0, 0))
        points, normals = sample_mesh(mesh, resolution)
    else:
        if suffix == ".pcd":
            from cells.io.pcd import read_pcd
            pts = read_pcd(path).finite().points.reshape(-1, 3).astype(np.float64)
        else:
            pts = np.asarray(o3d.io.read_point_cloud(str(path)).points)
        if len(pts) == 0:
            raise ValueError(f"{path}: no points")
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts * scale))
        pcd = pcd.voxel_down_sample(resolution)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(15))
        points, normals = np.asarray(pcd.points), np.asarray(pcd.normals)
        outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0
        normals[outward] *= -1
    return Model(name, points, normals, symmetric=symmetric, source=str(path))


def bin_part_models(resolution: float = 0.003) -> list[Model]:
    """The simulator's bin-picking parts as models (their meshes sampled)."""
    from cells.o3d import open3d as o3d
    from cells.sim.families import _part_models
    from cells.sim.meshes import part_mesh
    out = []
    for name, parts in sorted(_part_models().items()):
        mesh = o3d.geometry.TriangleMesh()
        for part in parts:
            mesh += part_mesh(part)
        points, normals = sample_mesh(mesh, resolution)
        out.append(Model(name, points, normals, source=f"sim:{name}"))
    return out
