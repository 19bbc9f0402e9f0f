"""Several frames of one view, registered by ICP and fused into the current organized
frame: less noise, fewer dropouts, with the image structure kept for the organized cells
after it (the occlusion study's optional multi-frame capture).

Each new frame is registered to the one before by point-to-plane ICP (Open3D); the
buffered frames are moved into the current camera, projected into its image, and every
pixel takes the mean of the depths that agree with the reference — the current depth, or
where the sensor returned nothing, the median of the others — within ``tolerance``·z.
A frame that does not register (fitness under ``min_fitness``: the camera moved to
another scene) empties the buffer.
"""

from __future__ import annotations

import warnings
from collections import deque
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from cells.types import Intrinsics, PointCloud
from graphkit import Cell, Input, Output, Params

if TYPE_CHECKING:
    import open3d as o3d


def fuse_depth(reference: np.ndarray, others: list[np.ndarray], tolerance: float
               ) -> np.ndarray:
    """(H, W) fused depth: per pixel, the mean of ``reference`` (NaN where missing) and
    the ``others`` (H, W each, NaN where nothing landed) that agree with it within
    ``tolerance`` × depth; where the reference is missing, the median of the others is
    the reference."""
    stack = np.stack([reference, *others])
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels stay NaN
        ref = np.where(np.isfinite(reference), reference, np.nanmedian(stack[1:], axis=0))
        agree = np.abs(stack - ref) <= tolerance * ref
        total = np.where(agree, stack, 0.0).sum(axis=0)
        count = agree.sum(axis=0)
        return np.where(count > 0, total / np.maximum(count, 1), np.nan).astype(np.float32)


def project_depth(points: np.ndarray, camera: Intrinsics) -> np.ndarray:
    """(H, W) depth image of points (N, 3) in the camera frame: the nearest point per
    pixel (a z-buffer), NaN where none lands."""
    flat, inside = camera.pixel_index(points)
    depth = np.full(camera.height * camera.width, np.inf, np.float32)
    np.minimum.at(depth, flat[inside], points[inside, 2].astype(np.float32))
    depth[~np.isfinite(depth)] = np.nan
    return depth.reshape(camera.height, camera.width)


class AccumulateFrames(Cell):
    """The current organized frame with the depth of up to ``frames`` frames of the same
    view, registered by ICP, fused into it (see the module doc)."""

    sequential: ClassVar[bool] = True
    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),)
    outputs = (Output("cloud", PointCloud, "organized (H, W, 3): the current view, "
                      "depth fused over the buffered frames"),
               Output("frames", int, "how many frames were fused into this one"))

    class Params(Params):
        frames: int = Field(3, ge=1, le=30, description="Frames fused (1: pass through).")
        tolerance: float = Field(0.01, gt=0, description="Relative depth agreement of a "
                                 "fused sample.")
        max_distance: float = Field(0.02, gt=0, description="ICP correspondence distance, "
                                    "metres.")
        min_fitness: float = Field(0.6, gt=0, le=1, description="Registered share below "
                                   "which the buffer starts again.")
        stride: int = Field(4, ge=1, description="Pixel step of the points ICP uses.")

    @classmethod
    def keeps_state(cls, params: Any) -> bool:
        """Only when fusing: one frame passes through and any scheduler may run it."""
        return params.frames > 1

    def start(self) -> None:
        """A new run starts with an empty buffer."""
        self._buffer: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self._previous: o3d.geometry.PointCloud | None = None

    def _sparse(self, cloud: PointCloud) -> o3d.geometry.PointCloud:
        from cells.o3d import open3d as o3d
        s = self.params.stride
        pts = cloud.points[::s, ::s].reshape(-1, 3)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
            pts[np.isfinite(pts).all(axis=1)].astype(np.float64)))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
            radius=4 * self.params.max_distance, max_nn=20))
        return pc

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        p = self.params
        if not cloud.organized:
            self.warn(f"needs an organized cloud, got {len(cloud)} points: passed through")
            return {"cloud": cloud, "frames": 1}
        if p.frames == 1:
            return {"cloud": cloud, "frames": 1}
        from cells.o3d import open3d as o3d
        current = self._sparse(cloud)
        if self._previous is not None and len(current.points) >= 10:
            res = o3d.pipelines.registration.registration_icp(
                self._previous, current, p.max_distance, np.eye(4),
                o3d.pipelines.registration.TransformationEstimationPointToPlane())
            if res.fitness < p.min_fitness:
                self._buffer.clear()
            else:  # previous → current: carry every buffered frame along
                step = np.asarray(res.transformation)
                self._buffer = deque((step @ pose, pts) for pose, pts in self._buffer)
        valid = cloud.points.reshape(-1, 3)
        valid = valid[np.isfinite(valid).all(axis=1)].astype(np.float64)
        camera = Intrinsics.from_cloud(cloud.points)
        others = []
        for pose, pts in self._buffer:
            moved = pts @ pose[:3, :3].T + pose[:3, 3]
            others.append(project_depth(moved, camera))
        depth = fuse_depth(cloud.points[..., 2], others, p.tolerance)
        fused = PointCloud((camera.pixel_rays() * depth[..., None]).astype(np.float32),
                           cloud.colors, None, cloud.labels)
        self._buffer.append((np.eye(4), valid))
        while len(self._buffer) > p.frames - 1:
            self._buffer.popleft()
        self._previous = current
        return {"cloud": fused, "frames": len(others) + 1}
