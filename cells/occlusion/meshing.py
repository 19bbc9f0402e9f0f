"""Meshing an object's points, finding its holes as boundary loops, and filling them.

Meshing methods (the ``method`` param, so they swap): ``marching_cubes`` on the algebraic
point set surface — a moving-least-squares surface of the points (Guennebaud & Gross
2007) — with MeshLab (``pymeshlab``), the grid method and the default; ``poisson``
(screened Poisson, Kazhdan & Hoppe 2013, Open3D; low-density vertices trimmed; about
0.4 s an object) and ``ball_pivoting`` (Bernardini et al. 1999, Open3D). Holes are loops of edges used by one triangle
only; those up to ``max_hole_edges`` edges are closed with MeshLab's hole filling
(triangulation of the loop in the manner of Liepa 2003) and the patch is faired by
Laplacian smoothing of its new vertices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field

from cells.types import Mesh, PointCloud
from graphkit import Cell, Input, Output, Params

Method = Literal["poisson", "ball_pivoting", "marching_cubes"]


def boundary_loops(triangles: np.ndarray) -> list[np.ndarray]:
    """Closed loops (vertex indices in order) of the edges used by one triangle only."""
    tri = np.asarray(triangles, np.int64)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    border = edges[counts[inverse.reshape(-1)] == 1]
    nxt: dict[int, int] = {}
    for a, b in border:
        nxt.setdefault(int(a), int(b))
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if len(loop) >= 3 and v == start:
            loops.append(np.array(loop))
    return loops


@dataclass(eq=False)
class ObjectMesh:
    """One object's surface: the mesh (camera frame, metres), the holes found (boundary
    loop lengths in edges) and those left open after filling."""

    label: int
    mesh: Mesh
    holes: list[int] = field(default_factory=list)
    left_open: list[int] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "vertices": len(self.mesh.vertices),
                "triangles": len(self.mesh.triangles), "holes": self.holes,
                "left_open": self.left_open}


def reconstruct(points: np.ndarray, method: Method, spacing: float) -> Mesh:
    """A triangle mesh of points (N, 3), metres."""
    from cells.o3d import open3d as o3d
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    pc = pc.voxel_down_sample(spacing)
    if method == "marching_cubes":
        import pymeshlab
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(np.asarray(pc.points)))
        ms.compute_normal_for_point_clouds(k=10)
        ms.generate_marching_cubes_apss(resolution=64)
        m = ms.current_mesh()
        return Mesh(m.vertex_matrix(), m.face_matrix())
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(4 * spacing, 30))
    # Outwards from the centre: table-top objects are near star-shaped, and Open3D's
    # tangent-plane propagation can run for many minutes on ragged completions.
    pts, nrm = np.asarray(pc.points), np.asarray(pc.normals)
    flip = np.einsum("ij,ij->i", nrm, pts - pts.mean(axis=0)) < 0
    nrm[flip] *= -1
    pc.normals = o3d.utility.Vector3dVector(nrm)
    if method == "ball_pivoting":
        radii = o3d.utility.DoubleVector([1.5 * spacing, 3 * spacing, 6 * spacing])
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pc, radii)
    else:
        mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pc, depth=7)
        density = np.asarray(density)
        mesh.remove_vertices_by_mask(density < np.quantile(density, 0.05))
    return Mesh.from_open3d(mesh)


def fill_holes(mesh: Mesh, max_edges: int, fair_steps: int = 3) -> Mesh:
    """The mesh with its holes of up to ``max_edges`` boundary edges closed and faired."""
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.triangles))
    ms.meshing_remove_duplicate_faces()
    ms.meshing_repair_non_manifold_edges()  # hole filling needs a manifold border
    ms.meshing_close_holes(maxholesize=max_edges + 1, newfaceselected=True)  # exclusive
    if fair_steps:
        ms.apply_coord_laplacian_smoothing(stepsmoothnum=fair_steps, selected=True)
    m = ms.current_mesh()
    return Mesh(m.vertex_matrix(), m.face_matrix())


class MeshObjects(Cell):
    """Each object's points (and its completion, when connected) meshed, its holes found
    as boundary loops and the small ones filled and faired."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"),
              Input("completions", list, "Completion per object (added points)",
                    default=None))
    outputs = (Output("meshes", list, "ObjectMesh per object"),)

    class Params(Params):
        method: Method = Field("marching_cubes", description="poisson | ball_pivoting | "
                               "marching_cubes (on the MLS surface).")
        spacing: float = Field(0.005, gt=0, description="Point spacing meshed, metres.")
        fill: bool = Field(True, description="Close holes up to max_hole_edges.")
        max_hole_edges: int = Field(100, ge=3, description="Largest hole closed, edges.")
        fair_steps: int = Field(3, ge=0, le=50, description="Laplacian fairing steps on "
                                "the patches' new vertices (0: plain hole filling, the "
                                "study's baseline).")
        min_points: int = Field(50, ge=4, description="Objects with fewer points are "
                                "left alone.")

    def process(self, cloud: PointCloud, labels: np.ndarray, completions: list | None
                ) -> dict[str, Any]:
        p = self.params
        added = {c.label: c.added for c in completions or []}
        out = []
        flat_labels = labels.reshape(-1)
        pts_all = cloud.points.reshape(-1, 3)
        valid = cloud.valid_mask().reshape(-1)
        for label in np.unique(flat_labels[flat_labels >= 2]):
            pts = pts_all[(flat_labels == label) & valid]
            if int(label) in added:
                pts = np.concatenate([pts, added[int(label)]])
            if len(pts) < p.min_points:
                continue
            try:
                mesh = reconstruct(pts, p.method, p.spacing)
            except RuntimeError as err:
                self.warn(f"object {int(label)}: meshing failed ({err})")
                continue
            if not len(mesh.triangles):
                continue
            holes = [len(loop) for loop in boundary_loops(mesh.triangles)]
            left = holes
            if p.fill and holes:
                import pymeshlab
                try:
                    mesh = fill_holes(mesh, p.max_hole_edges, p.fair_steps)
                except pymeshlab.PyMeshLabException as err:
                    self.warn(f"object {int(label)}: holes left open ({err})")
                left = [len(loop) for loop in boundary_loops(mesh.triangles)]
            out.append(ObjectMesh(int(label), mesh, holes, left))
        return {"meshes": out}
