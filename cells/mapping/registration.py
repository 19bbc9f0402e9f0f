"""Frame-to-model registration: point-to-plane ICP seeded by odometry, frames fused.

Each frame is voxel-downsampled with normals, predicted into the world by the odometry
increment since the previous frame applied to the previous registered pose, then aligned
by point-to-plane ICP (Chen & Medioni 1992; Open3D) against the fused model of all frames
so far, coarse to fine. Registering against the model rather than the last frame keeps the
error from accumulating and closes a loop when the robot comes back. The fused model is
itself the output cloud (world frame), voxel-averaged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params


def _to_o3d(points: np.ndarray, normals: np.ndarray | None = None) -> Any:
    from cells.o3d import open3d as o3d
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(normals.astype(np.float64))
    return pc


class RegisterFrames(Cell):
    """Camera poses by frame-to-model point-to-plane ICP seeded by odometry, and the
    fused cloud. Keeps the model across frames, so frames must come in order."""

    sequential = True
    inputs = (Input("cloud", PointCloud, "organized or unorganized, camera frame, metres"),
              Input("frame", RGBDFrame | None, "its pose is the odometry estimate (None "
                    "or no pose: constant-motion prediction)", default=None))
    outputs = (Output("pose", np.ndarray, "(4, 4) registered camera-to-world pose"),
               Output("frame", RGBDFrame | None, "the frame with the registered pose"),
               Output("fused", PointCloud, "all frames so far in the world frame, "
                      "voxel-averaged (N, 3) with normals"),
               Output("fitness", float, "share of the frame's points matched by ICP"))

    class Params(Params):
        voxel: float = Field(0.03, gt=0, description="Frame down-sampling, metres.")
        map_voxel: float = Field(0.02, gt=0, description="Fused model cell, metres.")
        normal_radius: float = Field(0.1, gt=0, description="Normal estimation radius, m.")
        max_distances: list[float] = Field([0.15, 0.06, 0.03], min_length=1,
                                           description="ICP correspondence distances, "
                                           "coarse to fine, metres.")
        iterations: int = Field(30, ge=1, description="ICP iterations per level.")
        max_range: float = Field(4.0, gt=0, description="Points farther are not used, m.")
        min_fitness: float = Field(0.3, ge=0, le=1, description="Below this the ICP "
                                   "result is refused and the prediction kept (warned).")

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self.start()

    def start(self) -> None:
        self._model: Any = None
        self._last_odom: np.ndarray | None = None
        self._last_pose: np.ndarray | None = None
        self._last_step = np.eye(4)

    def _frame_cloud(self, cloud: PointCloud) -> Any:
        from cells.o3d import open3d as o3d
        pts = cloud.points.reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(pts).all(axis=1) & (pts[:, 2] < self.params.max_range)
        pc = _to_o3d(pts[keep]).voxel_down_sample(self.params.voxel)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(self.params.normal_radius,
                                                                 30))
        pc.orient_normals_towards_camera_location(np.zeros(3))
        return pc

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        from cells.o3d import open3d as o3d
        p = self.params
        odom = None if frame is None or frame.pose is None else frame.pose
        if self._last_pose is None:
            predicted = odom if odom is not None else np.eye(4)
        elif odom is not None and self._last_odom is not None:
            predicted = self._last_pose @ (np.linalg.inv(self._last_odom) @ odom)
        else:
            predicted = self._last_pose @ self._last_step
        source = self._frame_cloud(cloud)
        pose, fitness = predicted, 1.0
        if self._model is not None and len(source.points) >= 10:
            est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
            crit = o3d.pipelines.registration.ICPConvergenceCriteria(
                max_iteration=p.iterations)
            current = predicted
            for dist in p.max_distances:
                res = o3d.pipelines.registration.registration_icp(
                    source, self._model, dist, current, est, crit)
                current, fitness = res.transformation, float(res.fitness)
            if fitness >= p.min_fitness:
                pose = np.asarray(current)
            else:
                self.warn(f"ICP fitness {fitness:.2f} below {p.min_fitness}: kept the "
                          "odometry prediction")
        world = o3d.geometry.PointCloud(source)
        world.transform(pose)
        self._model = world if self._model is None else (self._model + world)
        self._model = self._model.voxel_down_sample(p.map_voxel)
        if self._last_pose is not None:
            self._last_step = np.linalg.inv(self._last_pose) @ pose
        self._last_pose, self._last_odom = pose, odom
        fused = PointCloud(np.asarray(self._model.points, np.float32),
                           normals=np.asarray(self._model.normals, np.float32))
        out_frame = None
        if frame is not None:
            out_frame = RGBDFrame(frame.depth, frame.intrinsics, frame.color, pose,
                                  frame.timestamp, frame.index)
        return {"pose": pose, "frame": out_frame, "fused": fused, "fitness": fitness}
