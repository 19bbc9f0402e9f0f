"""Normal-estimation cells: organized (image neighbours) and unorganized (KD-tree)."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.features.organized_normals import organized_normals
from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params


class OrganizedNormals(Cell):
    """Normals of an organized cloud from image-neighbour tangents (fast, no KD-tree)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), metres"),)
    outputs = (Output("cloud", PointCloud, "the same cloud with (H, W, 3) unit normals "
                      "facing the camera, NaN where undefined"),)

    class Params(Params):
        step: int = Field(1, ge=1, le=8, description="Tangent half-width, pixels.")
        smooth: int = Field(1, ge=0, le=8, description="Averaging radius, pixels.")
        max_depth_change: float = Field(0.02, gt=0, description="Relative depth step "
                                        "that separates surfaces.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        if len(cloud) == 0:  # nothing to do (also an empty unorganized cloud)
            return {"cloud": PointCloud(cloud.points, cloud.colors,
                                        np.zeros(cloud.points.shape, np.float32),
                                        cloud.labels)}
        if not cloud.organized:
            self.warn(f"needs an organized cloud, got {len(cloud)} unorganized points: "
                      "normals left undefined (use Normals for unorganized clouds)")
            return {"cloud": PointCloud(cloud.points, cloud.colors,
                                        np.full(cloud.points.shape, np.nan, np.float32),
                                        cloud.labels)}
        if min(cloud.shape) <= 2 * self.params.step:
            normals = np.full(cloud.points.shape, np.nan, np.float32)
        else:
            normals = organized_normals(cloud.points, self.params.step, self.params.smooth,
                                        self.params.max_depth_change)
        return {"cloud": PointCloud(cloud.points, cloud.colors, normals, cloud.labels)}


class Normals(Cell):
    """Normals from the k nearest neighbours in a KD-tree (Open3D), facing the camera."""

    inputs = (Input("cloud", PointCloud, "organized or unorganized, metres"),)
    outputs = (Output("cloud", PointCloud, "the same cloud with unit normals"),)

    class Params(Params):
        k: int = Field(20, ge=3, description="Neighbours per point.")
        radius: float | None = Field(None, gt=0, description="Search radius, metres "
                                     "(hybrid search with k as the cap); null: k only.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        from cells.o3d import open3d as o3d
        valid = cloud.valid_mask().reshape(-1)
        normals = np.full((len(valid), 3), np.nan, np.float32)
        if valid.sum() >= 3:
            pc = cloud.finite().to_open3d()
            search = (o3d.geometry.KDTreeSearchParamKNN(self.params.k)
                      if self.params.radius is None else
                      o3d.geometry.KDTreeSearchParamHybrid(self.params.radius, self.params.k))
            pc.estimate_normals(search)
            pc.orient_normals_towards_camera_location(np.zeros(3))
            normals[valid] = np.asarray(pc.normals, np.float32)
        return {"cloud": PointCloud(cloud.points, cloud.colors,
                                    normals.reshape(cloud.points.shape), cloud.labels)}
