"""The simulator's bin-picking parts as a model set: ``ModelLibrary(db="sim:bin_parts")``
finds it through the ``cells.model_sets`` entry-point group, so the rooms that recognize
parts never import the simulator."""

from __future__ import annotations

import numpy as np

from cells.models.model import Model, sample_mesh
from cells.sim.families import _part_models
from cells.sim.meshes import part_mesh
from cells.types import Mesh


def bin_part_models(resolution: float = 0.003) -> list[Model]:
    """The simulator's bin-picking parts as models (their meshes sampled)."""
    from cells.o3d import open3d as o3d
    out = []
    for name, parts in sorted(_part_models().items()):
        mesh = o3d.geometry.TriangleMesh()
        for part in parts:
            mesh += part_mesh(part)
        surface = Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles))
        points, normals = sample_mesh(mesh, resolution)
        out.append(Model(name, points, normals, source=f"sim:{name}", mesh=surface))
    return out
