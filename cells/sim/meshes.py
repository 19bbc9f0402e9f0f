"""Triangle meshes of scene shapes (Open3D primitives), in the object frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from cells.sim.scene import Part, SceneObject
from cells.types import Mesh

CYLINDER_RESOLUTION = 32
SPHERE_RESOLUTION = 16


def part_mesh(part: Part) -> Any:
    """Open3D legacy mesh of one part, centred on its offset."""
    from cells.o3d import open3d as o3d
    if part.kind == "box":
        sx, sy, sz = part.size
        m = o3d.geometry.TriangleMesh.create_box(sx, sy, sz)
        m.translate((-sx / 2, -sy / 2, -sz / 2))
    elif part.kind == "cylinder":
        r, h = part.size
        m = o3d.geometry.TriangleMesh.create_cylinder(r, h, resolution=CYLINDER_RESOLUTION)
    elif part.kind == "sphere":
        m = o3d.geometry.TriangleMesh.create_sphere(part.size[0], resolution=SPHERE_RESOLUTION)
    else:
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(part.vertices)),
                                      o3d.utility.Vector3iVector(np.asarray(part.triangles)))
    m.transform(np.asarray(part.offset, dtype=np.float64))
    return m


def object_mesh(obj: SceneObject) -> Mesh:
    """The complete mesh of an object in its own frame (parts merged)."""
    vertices, triangles, base = [], [], 0
    for part in obj.parts:
        m = part_mesh(part)
        v = np.asarray(m.vertices)
        vertices.append(v)
        triangles.append(np.asarray(m.triangles) + base)
        base += len(v)
    return Mesh(np.concatenate(vertices), np.concatenate(triangles))


def add_to_raycasting(scene: Any, mesh: Mesh) -> int:
    """Add ``mesh`` (world frame) to an Open3D ``RaycastingScene``; return its geometry id."""
    from cells.o3d import open3d as o3d
    return int(scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                   o3d.core.Tensor(mesh.triangles.astype(np.uint32))))
