"""Point-cloud filters: pass-through, crop box, organized down-sampling, voxel grid,
outlier removal.

Filters of organized clouds keep the image shape by turning removed points into NaN, so
labels computed later still map onto the sensor's pixels.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import pydantic
from pydantic import Field

from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params

CLOUD_IN = Input("cloud", PointCloud, "organized (H, W, 3) or unorganized (N, 3), metres")


def with_mask(cloud: PointCloud, keep: np.ndarray) -> PointCloud:
    """Organized: NaN where ``keep`` is False; unorganized: only the kept points."""
    if not cloud.organized:
        return cloud.select(keep)
    points = np.where(keep[..., None], cloud.points, np.float32(np.nan))
    normals = (None if cloud.normals is None else
               np.where(keep[..., None], cloud.normals, np.float32(np.nan)))
    return PointCloud(points, cloud.colors, normals, cloud.labels)


def _open3d_filter(cloud: PointCloud, min_points: int, run: Any) -> PointCloud:
    """Apply an Open3D outlier filter (``run(pc) -> (pc, kept indices)``) to the finite
    points and map the result back onto ``cloud`` (NaN for removed organized points)."""
    valid = cloud.valid_mask().reshape(-1)
    if valid.sum() < min_points:
        return cloud
    _, kept = run(cloud.finite().to_open3d())
    keep = np.zeros(len(valid), bool)
    keep[np.flatnonzero(valid)[np.asarray(kept, dtype=np.int64)]] = True
    return with_mask(cloud, keep.reshape(cloud.shape))


class PassThrough(Cell):
    """Keep points whose coordinate on ``axis`` lies in [min, max] (organization kept)."""

    inputs = (CLOUD_IN,)
    outputs = (Output("cloud", PointCloud, "same shape; removed points are NaN when "
                      "organized"),)

    class Params(Params):
        axis: Literal["x", "y", "z"] = Field("z", description="Camera-frame axis.")
        min: float = Field(0.0, description="Lower limit, metres.")
        max: float = Field(3.0, description="Upper limit, metres.")

        @pydantic.model_validator(mode="after")
        def _order(self) -> Any:
            if self.min > self.max:
                raise ValueError("min must not exceed max")
            return self

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        v = cloud.points[..., "xyz".index(self.params.axis)]
        with np.errstate(invalid="ignore"):
            keep = (v >= self.params.min) & (v <= self.params.max)
        return {"cloud": with_mask(cloud, keep)}


class CropBox(Cell):
    """Keep the points inside an axis-aligned box (PCL's CropBox), in the camera frame or,
    with the frame's camera pose, in the world frame: a bin's interior, a work cell. A
    box on the ``box`` input (FindBin's) replaces the params' for that frame. A frame
    without a pose in ``world`` mode passes uncropped, with a warning."""

    inputs = (CLOUD_IN,
              Input("frame", RGBDFrame | None, "for the camera pose ('world')",
                    default=None),
              Input("box", dict | None, "{'min', 'max'} (x, y, z) metres replacing the "
                    "params' box (FindBin)", default=None))
    outputs = (Output("cloud", PointCloud, "same shape; removed points are NaN when "
                      "organized"),)

    class Params(Params):
        min: tuple[float, float, float] = Field(description="Lower corner (x, y, z), "
                                                "metres.")
        max: tuple[float, float, float] = Field(description="Upper corner (x, y, z), "
                                                "metres.")
        frame: Literal["camera", "world"] = Field("world", description="Frame of the "
                                                  "box.")

        @pydantic.model_validator(mode="after")
        def _order(self) -> Any:
            if any(lo > hi for lo, hi in zip(self.min, self.max)):
                raise ValueError(f"min {list(self.min)} must not exceed max "
                                 f"{list(self.max)} on any axis")
            return self

    def process(self, cloud: PointCloud, frame: RGBDFrame | None,
                box: dict | None = None) -> dict[str, Any]:
        points = cloud.points
        lo, hi = (self.params.min, self.params.max) if box is None else (box["min"],
                                                                          box["max"])
        if self.params.frame == "world":
            if frame is None or frame.pose is None:
                self.warn("no camera pose: nothing cropped")
                return {"cloud": cloud}
            pose = np.asarray(frame.pose, float)
            points = points @ pose[:3, :3].T + pose[:3, 3]
        with np.errstate(invalid="ignore"):
            keep = ((points >= np.array(lo)) & (points <= np.array(hi))).all(axis=-1)
        return {"cloud": with_mask(cloud, keep)}


class OrganizedDownsample(Cell):
    """Keep every ``stride``-th row and column of an organized cloud (a cheap, exact
    image-pyramid level); unorganized clouds keep every stride²-th point."""

    inputs = (CLOUD_IN,)
    outputs = (Output("cloud", PointCloud, "(H/stride, W/stride, 3) when organized"),)

    class Params(Params):
        stride: int = Field(2, ge=1, le=16, description="Pixel step.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        s = self.params.stride
        if not cloud.organized:
            return {"cloud": cloud.select(np.arange(0, len(cloud), s * s))}
        pick = (slice(None, None, s), slice(None, None, s))

        def sub(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.ascontiguousarray(a[pick])
        # colours stay a strided view of the input (nothing downstream computes on them)
        colors = None if cloud.colors is None else cloud.colors[pick]
        return {"cloud": PointCloud(sub(cloud.points), colors, sub(cloud.normals),
                                    sub(cloud.labels))}


class VoxelGrid(Cell):
    """Average the points in each cubic voxel of side ``leaf`` (Open3D); unorganized out."""

    inputs = (CLOUD_IN,)
    outputs = (Output("cloud", PointCloud, "(M, 3) voxel centroids, metres"),)

    class Params(Params):
        leaf: float = Field(0.005, gt=0, description="Voxel side, metres.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        finite = cloud.finite()
        if not len(finite):
            return {"cloud": finite}
        down = finite.to_open3d().voxel_down_sample(self.params.leaf)
        return {"cloud": PointCloud.from_open3d(down)}


class StatisticalOutlierRemoval(Cell):
    """Remove points whose mean distance to their k neighbours exceeds the mean by more
    than ``std_ratio`` standard deviations (Open3D; PCL's StatisticalOutlierRemoval)."""

    inputs = (CLOUD_IN,)
    outputs = (Output("cloud", PointCloud, "same shape; outliers NaN when organized"),)

    class Params(Params):
        k: int = Field(10, ge=2, description="Neighbours per point.")
        std_ratio: float = Field(1.0, gt=0, description="Threshold in standard deviations.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        return {"cloud": _open3d_filter(cloud, self.params.k + 1, lambda pc: (
            pc.remove_statistical_outlier(self.params.k, self.params.std_ratio)))}


class RadiusOutlierRemoval(Cell):
    """Remove points with fewer than ``min_neighbors`` others within ``radius`` (Open3D)."""

    inputs = (CLOUD_IN,)
    outputs = (Output("cloud", PointCloud, "same shape; outliers NaN when organized"),)

    class Params(Params):
        radius: float = Field(0.02, gt=0, description="Search radius, metres.")
        min_neighbors: int = Field(5, ge=1, description="Neighbours needed to stay.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        return {"cloud": _open3d_filter(cloud, 1, lambda pc: pc.remove_radius_outlier(
            self.params.min_neighbors, self.params.radius))}
