"""Recognition models as the simulator's bin parts: a model database's models rendered in
simulated bins (``KinectSource`` param ``bin_models``), so the pose acceptance can be
trained on the user's own parts (``graphkit models train``).

A model added from a mesh brings that mesh. A model from a point cloud alone gets a
surface reconstructed from its points and normals (screened Poisson, Kazhdan & Hoppe
2013, through Open3D), trimmed where the points are sparse. Either is simplified to at
most ``MAX_TRIANGLES`` (quadric decimation, Garland & Heckbert 1997): at a Kinect's
resolution finer triangles change no pixel, and every frame's truth carries the scene.
"""

from __future__ import annotations

import numpy as np

from cells.errors import DataError
from cells.models.model import Model
from cells.sim.scene import Part, mesh_part
from cells.types import Mesh

MAX_TRIANGLES = 3000
POISSON_DEPTH = 7  # octree depth: cells of diameter / 128, some 0.5 mm on a 6 cm part


def reconstructed_surface(model: Model) -> Mesh:
    """A closed surface through a point-cloud model's points (its normals must point
    outwards); ``DataError`` naming the model when no surface comes out."""
    from cells.o3d import open3d as o3d
    if len(model.points) < 100:
        raise DataError(f"model '{model.name}' ({model.source}): {len(model.points)} "
                        f"points, too few to reconstruct the surface a simulated bin "
                        f"needs; add it from a mesh (STL/OBJ/PLY)")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points))
    pcd.normals = o3d.utility.Vector3dVector(model.normals)
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        pcd, depth=POISSON_DEPTH)
    density = np.asarray(density)
    if len(density) == 0:
        raise DataError(f"model '{model.name}' ({model.source}): no surface could be "
                        f"reconstructed from its points; add it from a mesh")
    # Poisson closes the surface everywhere: drop the vertices no points were near
    mesh.remove_vertices_by_mask(density < np.quantile(density, 0.05))
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles))


def simplified(mesh: Mesh, most: int = MAX_TRIANGLES) -> Mesh:
    """``mesh`` with at most ``most`` triangles (quadric decimation), cleaned."""
    from cells.o3d import open3d as o3d
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                  o3d.utility.Vector3iVector(mesh.triangles))
    m.remove_duplicated_vertices()
    m.remove_degenerate_triangles()
    if len(m.triangles) > most:
        m = m.simplify_quadric_decimation(most)
    return Mesh(np.asarray(m.vertices), np.asarray(m.triangles))


def model_parts(models: list[Model]) -> dict[str, list[Part]]:
    """Model name → its one mesh piece, for ``families.bin_scene``."""
    out = {}
    for model in models:
        surface = model.mesh if model.mesh is not None else reconstructed_surface(model)
        small = simplified(surface)
        out[model.name] = [mesh_part(small.vertices, small.triangles)]
    return out


def database_parts(path: str) -> dict[str, list[Part]]:
    """The parts of every model in the model database at ``path``."""
    from cells.models.db import ModelDB
    db = ModelDB(path, create=False)
    try:
        models = [db.get(n) for n in db.names()]
    finally:
        db.close()
    if not models:
        raise DataError(f"{path}: the database holds no models to put in a bin")
    return model_parts(models)
