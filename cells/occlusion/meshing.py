"""Meshing an object's points, finding its holes as boundary loops, and filling them.

Meshing methods (the ``method`` param, so they swap): ``ball_pivoting`` (Bernardini et
al. 1999, Open3D), the default; ``marching_cubes`` on the algebraic point set surface — a
moving-least-squares surface of the points (Guennebaud & Gross 2007) — with MeshLab
(``pymeshlab``), the grid method; ``poisson`` (screened Poisson, Kazhdan & Hoppe 2013,
Open3D; low-density vertices trimmed; about 0.4 s an object). Holes are loops of edges used by one triangle
only; those up to ``max_hole_edges`` edges are closed with MeshLab's hole filling
(triangulation of the loop in the manner of Liepa 2003) and the patch is faired by
Laplacian smoothing of its new vertices.

Every mesh is made valid before it leaves (``valid_mesh``): no non-finite vertex, no
degenerate or duplicate triangle, no vertex farther than ``max_gap`` from the points it
was built from (a surface the points do not support is not the object's), consistently
oriented and facing outwards where it is closed. An object whose mesh does not survive
that gets no mesh (its points are still written) and a warning.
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


MIN_TRIANGLES = 4  # fewer left after cleaning: no mesh


def valid_mesh(mesh: Mesh, points: np.ndarray, max_gap: float) -> Mesh | None:
    """``mesh`` made valid against the points (N, 3) it was built from, or None when
    fewer than ``MIN_TRIANGLES`` triangles survive: triangles with a non-finite vertex
    or a vertex farther than ``max_gap`` (m) from every point dropped; duplicate
    vertices merged; degenerate (zero-area) and duplicate triangles dropped; unused
    vertices dropped; the triangles oriented consistently (Open3D's
    ``orient_triangles``, where the mesh is edge-manifold) and outwards (a positive
    signed volume) when the mesh is closed."""
    from scipy.spatial import cKDTree

    from cells.o3d import open3d as o3d
    v, t = np.asarray(mesh.vertices, float), np.asarray(mesh.triangles, np.int64)
    finite = np.isfinite(v).all(axis=1)
    near = np.zeros(len(v), bool)
    if finite.any() and len(points):
        d, _ = cKDTree(points).query(v[finite], distance_upper_bound=max_gap)
        near[np.flatnonzero(finite)] = np.isfinite(d)
    t = t[near[t].all(axis=1)] if len(t) else t
    if len(t) < MIN_TRIANGLES:
        return None
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.where(finite[:, None], v, 0)),
                                  o3d.utility.Vector3iVector(t.astype(np.int32)))
    m.remove_duplicated_vertices()
    m.remove_degenerate_triangles()
    m.remove_duplicated_triangles()
    m.remove_unreferenced_vertices()
    tri = np.asarray(m.triangles)
    v = np.asarray(m.vertices)
    if len(tri):  # zero-area triangles with three distinct vertices (collinear)
        area = np.linalg.norm(np.cross(v[tri[:, 1]] - v[tri[:, 0]],
                                       v[tri[:, 2]] - v[tri[:, 0]]), axis=1)
        if (area <= 1e-14).any():
            m.remove_triangles_by_mask(area <= 1e-14)
            m.remove_unreferenced_vertices()
    if len(m.triangles) < MIN_TRIANGLES:
        return None
    if m.is_edge_manifold():
        m.orient_triangles()
        if m.is_watertight():
            tri, v = np.asarray(m.triangles), np.asarray(m.vertices)
            volume = np.einsum("ij,ij->i", v[tri[:, 0]],
                               np.cross(v[tri[:, 1]], v[tri[:, 2]])).sum() / 6
            if volume < 0:
                m.triangles = o3d.utility.Vector3iVector(tri[:, ::-1].copy())
    return Mesh(np.asarray(m.vertices), np.asarray(m.triangles))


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


def mesh_points(points: np.ndarray, p: Any
                ) -> tuple[tuple[Mesh, list[int], list[int]] | None, str]:
    """((the valid mesh, its holes, those left open), "") of an object's points (N, 3)
    with ``MeshObjects``' params ``p``; (None, why) when no valid mesh comes of them."""
    import pymeshlab
    gap = p.max_gap_spacings * p.spacing
    try:
        mesh = valid_mesh(reconstruct(points, p.method, p.spacing), points, gap)
    except (RuntimeError, pymeshlab.PyMeshLabException) as err:
        return None, f"meshing failed ({err})"
    if mesh is None:
        return None, f"{p.method} made no valid mesh of its {len(points)} points"
    holes = [len(loop) for loop in boundary_loops(mesh.triangles)]
    left = holes
    if p.fill and holes:
        try:
            filled = valid_mesh(fill_holes(mesh, p.max_hole_edges, p.fair_steps), points,
                                gap)
        except pymeshlab.PyMeshLabException:
            filled = None  # the holes stay open
        if filled is not None:
            mesh = filled
            left = [len(loop) for loop in boundary_loops(mesh.triangles)]
    return (mesh, holes, left), ""


class MeshObjects(Cell):
    """Each object's points (and its completion, when connected) meshed, its holes found
    as boundary loops and the small ones filled and faired."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"),
              Input("completions", list, "Completion per object (added points)",
                    default=None))
    outputs = (Output("meshes", list, "ObjectMesh per object"),)

    class Params(Params):
        method: Method = Field("ball_pivoting", description="ball_pivoting | poisson | "
                               "marching_cubes (on the MLS surface). Ball pivoting: on "
                               "the occlusion scenes of seeds 0–9, its meshes lie nearest "
                               "the true surfaces (Chamfer 13.2 mm, against 13.0 for "
                               "Poisson at 8× its time and 14.4 for marching cubes, which "
                               "meshes a fifth of the hidden objects not at all).")
        spacing: float = Field(0.005, gt=0, description="Point spacing meshed, metres.")
        fill: bool = Field(True, description="Close holes up to max_hole_edges.")
        max_hole_edges: int = Field(100, ge=3, description="Largest hole closed, edges.")
        fair_steps: int = Field(3, ge=0, le=50, description="Laplacian fairing steps on "
                                "the patches' new vertices (0: plain hole filling, the "
                                "study's baseline).")
        min_points: int = Field(50, ge=4, description="Objects with fewer points are "
                                "left alone.")
        max_gap_spacings: float = Field(1.5, gt=0, description="Mesh vertices farther "
                                        "than this many spacings from every point the "
                                        "mesh was built from are cut away: a surface "
                                        "the points do not support.")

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
            made, why = mesh_points(pts, p)
            if made is None:
                self.warn(f"object {int(label)}: {why}; its points are written without a "
                          f"mesh")
                continue
            mesh, holes, left = made
            out.append(ObjectMesh(int(label), mesh, holes, left))
        return {"meshes": out}
