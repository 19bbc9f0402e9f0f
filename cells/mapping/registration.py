"""Frame-to-model registration: point-to-plane ICP seeded by odometry, frames fused.

Each frame is voxel-downsampled with normals, predicted into the world by the odometry
increment since the previous frame applied to the previous registered pose, then aligned
by point-to-plane ICP (Chen & Medioni 1992) against the fused model of all frames so far,
coarse to fine. Registering against the model rather than the last frame keeps the error
from accumulating and closes a loop when the robot comes back. The fused model is itself
the output cloud (world frame), voxel-averaged.

``motion: planar`` (default, a ground robot) solves for x, y and yaw only, gravity being
known, with the odometry increment as a Gaussian prior: a view of one wall and the floor
leaves sliding along the wall unconstrained, and the prior then keeps the odometry there
instead of letting ICP drift. ``motion: full`` is Open3D's 6-DoF point-to-plane ICP.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from cells.geometry.kinect_noise import axial_sigma
from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params

MIN_POINTS = 10  # fewer usable points in a frame: no registration, no fusion


def _to_o3d(points: np.ndarray, normals: np.ndarray | None = None) -> Any:
    from cells.o3d import open3d as o3d
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(normals.astype(np.float64))
    return pc


def reliable_points(cloud: PointCloud, max_range: float, edge_margin: int) -> np.ndarray:
    """(N, 3) finite points of a camera-frame cloud nearer than ``max_range`` (m), and,
    for organized clouds, not within ``edge_margin`` pixels of a depth jump: mixed pixels,
    lateral noise and shadow borders move with the viewpoint, not with the scene."""
    pts = cloud.points.reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(pts).all(axis=1) & (pts[:, 2] < max_range)
    if cloud.organized and edge_margin:
        from cells.geometry.image import dilate
        from cells.segmentation.organized import depth_breaks
        keep &= ~dilate(depth_breaks(cloud.points, 0.03), edge_margin).reshape(-1)
    return pts[keep]


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def planar_icp(points: np.ndarray, model: Any, model_normals: np.ndarray, pose: np.ndarray,
               prior_sigma: np.ndarray, distances: list[float], iterations: int,
               noise: float = 0.01) -> tuple[np.ndarray, float]:
    """Refine a camera-to-world ``pose`` (4, 4) by point-to-plane ICP in x, y, yaw.

    points : (N, 3) camera frame. model : cKDTree of the world model; model_normals its
    (M, 3) unit normals. prior_sigma : 1-sigma of the prediction in (x m, y m, yaw rad).
    noise : residual scale (m) that weighs the data against the prior; Huber weights
    beyond it. Returns the pose and the share of points with a correspondence.
    """
    world = points @ pose[:3, :3].T + pose[:3, 3]
    centre = pose[:3, 3].copy()
    info = (noise / axial_sigma(np.maximum(points[:, 2], 0.4))) ** 2  # near points count more
    info /= info.mean()
    prior = np.diag(1.0 / np.maximum(prior_sigma, 1e-6) ** 2) * noise ** 2
    total = np.zeros(3)  # (x, y, yaw) correction so far
    fitness = 0.0
    for dist in distances:
        for _ in range(iterations):
            d, idx = model.query(world, distance_upper_bound=dist)
            ok = np.isfinite(d)
            fitness = float(ok.mean()) if len(ok) else 0.0
            if ok.sum() < 10:
                break
            p, n = world[ok], model_normals[idx[ok]]
            q = model.data[idx[ok]]
            r = np.einsum("ij,ij->i", n, p - q)
            lever = p - centre
            jac = np.column_stack([n[:, 0], n[:, 1], n[:, 1] * lever[:, 0]
                                   - n[:, 0] * lever[:, 1]])
            w = info[ok] * np.minimum(1.0, noise / np.maximum(np.abs(r), 1e-9))  # Huber
            a = jac.T @ (jac * w[:, None]) + prior
            b = -(jac.T @ (w * r)) - prior @ total
            step = np.linalg.solve(a, b)
            total += step
            rot = _rot_z(step[2])
            world = (world - centre) @ rot.T + centre + np.array([step[0], step[1], 0.0])
            centre = centre + np.array([step[0], step[1], 0.0])
            if np.abs(step[:2]).max() < 1e-4 and abs(step[2]) < 1e-4:
                break
    out = pose.copy()
    rot = _rot_z(total[2])
    out[:3, :3] = rot @ pose[:3, :3]
    out[:3, 3] = pose[:3, 3] + np.array([total[0], total[1], 0.0])
    return out, fitness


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
        edge_margin: int = Field(2, ge=0, description="Pixels beside depth jumps left "
                                 "out (organized clouds), pixels.")
        motion: Literal["planar", "full"] = Field(
            "planar", description="planar: x, y, yaw with the odometry as prior (ground "
            "robot, gravity known); full: 6-DoF Open3D ICP.")
        odometry_sigma: list[float] = Field(
            [0.05, 0.05], min_length=2, max_length=2, description="Prior 1-sigma of the "
            "odometry increment: share of the distance driven and of the angle turned.")
        min_sigma: list[float] = Field([0.005, 0.005], min_length=2, max_length=2,
                                       description="Prior 1-sigma floor: metres, radians.")

    def start(self) -> None:
        self._model: Any = None
        self._last_odom: np.ndarray | None = None
        self._last_pose: np.ndarray | None = None
        self._last_step = np.eye(4)

    def _frame_cloud(self, cloud: PointCloud) -> Any:
        from cells.o3d import open3d as o3d
        pts = reliable_points(cloud, self.params.max_range, self.params.edge_margin)
        pc = _to_o3d(pts).voxel_down_sample(self.params.voxel)
        if len(pc.points) < MIN_POINTS:
            return pc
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
        if len(source.points) < MIN_POINTS:
            self.warn(f"fewer than {MIN_POINTS} usable points: pose predicted, frame not "
                      "fused")
            return self._result(frame, predicted, 0.0)
        if self._model is not None and p.motion == "planar":
            from scipy.spatial import cKDTree
            step = np.linalg.inv(self._last_pose) @ predicted
            moved = float(np.linalg.norm(step[:2, 3]))
            a, b = self._last_pose[:2, 2], predicted[:2, 2]
            turned = abs(float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))
            sig_t = max(p.odometry_sigma[0] * moved, p.min_sigma[0])
            sig_r = max(p.odometry_sigma[1] * turned + p.odometry_sigma[0] * moved,
                        p.min_sigma[1])
            current, fitness = planar_icp(
                np.asarray(source.points), cKDTree(np.asarray(self._model.points)),
                np.asarray(self._model.normals), predicted, np.array([sig_t, sig_t, sig_r]),
                p.max_distances, p.iterations)
            if fitness >= p.min_fitness:
                pose = current
            else:
                self.warn(f"ICP fitness {fitness:.2f} below {p.min_fitness}: kept the "
                          "odometry prediction")
        elif self._model is not None:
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
        return self._result(frame, pose, fitness)

    def _result(self, frame: RGBDFrame | None, pose: np.ndarray, fitness: float
                ) -> dict[str, Any]:
        if self._model is None:
            fused = PointCloud(np.zeros((0, 3), np.float32))
        else:
            fused = PointCloud(np.asarray(self._model.points, np.float32),
                               normals=np.asarray(self._model.normals, np.float32))
        out_frame = None
        if frame is not None:
            out_frame = RGBDFrame(frame.depth, frame.intrinsics, frame.color, pose,
                                  frame.timestamp, frame.index)
        return {"pose": pose, "frame": out_frame, "fused": fused, "fitness": fitness}
