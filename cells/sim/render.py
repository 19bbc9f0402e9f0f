"""Render a scene as a Kinect v1 would see it: Open3D ray casting plus the error model.

One primary ray per pixel gives the ideal depth, the surface normal (for the incidence
angle and shading) and the object hit (ground-truth labels). Projector shadows use
``test_occlusions`` from the projector — offset by the baseline along the camera's x axis
— towards every hit point. The rest of the error model is image arithmetic
(:mod:`cells.sim.kinect_model`). Building a :class:`SceneRenderer` is done once per scene;
``render`` once per frame.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from cells.geometry.image import dilate
from cells.sim.kinect_model import (
    KinectNoise,
    apply_depth_noise,
    discontinuities,
    epipolar_shadows,
    infrared_dropout,
    lateral_sigma,
    register_to_colour,
    resample_lateral,
)
from cells.sim.meshes import add_to_raycasting, object_mesh
from cells.sim.scene import Scene
from cells.types import GroundTruth, Mesh, ObjectTruth, RGBDFrame

BACKGROUND_RGB = np.array([40, 40, 46], np.uint8)
SHADE_LEVELS = 64


def thread_budget() -> int:
    """Threads for Open3D ray casting: ``OMP_NUM_THREADS`` when set, else 0 = all cores."""
    from cells.parallel import omp_budget
    return omp_budget()


class SceneRenderer:
    """Ray-casting renderer of one scene (objects static, camera fixed)."""

    def __init__(self, scene: Scene):
        from cells.o3d import open3d as o3d
        self.scene = scene
        self.intrinsics = scene.camera.intrinsics
        self.cam_pose = scene.camera.matrix
        self.world_to_cam = np.linalg.inv(self.cam_pose)
        labels = scene.labels()
        self._rc = o3d.t.geometry.RaycastingScene()
        self.meshes: list[Mesh] = []
        geom_label, geom_color, geom_ir = [], [], []
        for obj in scene.objects:
            mesh = object_mesh(obj)
            self.meshes.append(mesh)
            gid = add_to_raycasting(self._rc, mesh.transformed(obj.matrix))
            assert gid == len(geom_label), "geometry ids must follow insertion order"
            geom_label.append(labels[obj.name])
            geom_color.append(np.clip(np.asarray(obj.color) * 255, 0, 255))
            geom_ir.append((obj.reflectance, obj.shiny))
        self._geom_label = np.array(geom_label + [0], np.uint32)  # last: no hit
        self._geom_reflectance = np.array([r for r, _ in geom_ir] + [1.0], np.float32)
        self._geom_shiny = np.array([sh for _, sh in geom_ir] + [False], bool)
        shade = 0.35 + 0.65 * np.linspace(0.0, 1.0, SHADE_LEVELS, dtype=np.float32)
        lut = np.array(geom_color, np.float32)[:, None, :] * shade[None, :, None]
        lut = np.concatenate([lut, np.broadcast_to(BACKGROUND_RGB, (1, SHADE_LEVELS, 3))])
        rgba = np.zeros(lut.shape[:2] + (4,), np.uint8)
        rgba[..., :3] = lut
        self._color_lut = rgba.reshape(-1, 4).view(np.uint32).reshape(-1)
        self._ideal: dict[str, np.ndarray] | None = None
        self._objects: list[ObjectTruth] | None = None
        self.set_camera(self.cam_pose)

    def set_camera(self, pose: np.ndarray) -> None:
        """Move the camera to ``pose`` (camera-to-world 4×4) and forget cached renders."""
        from cells.o3d import open3d as o3d
        self.cam_pose = np.asarray(pose, np.float64)
        self.world_to_cam = np.linalg.inv(self.cam_pose)
        cam_dirs = self.intrinsics.pixel_rays().reshape(-1, 3)  # camera frame, z = 1
        rot = self.cam_pose[:3, :3].astype(np.float32)
        self._dirs = cam_dirs @ rot.T  # world frame, |d| = 1/cos(angle to the axis)
        self._unit_dirs = self._dirs / np.linalg.norm(self._dirs, axis=1, keepdims=True)
        self._rays = o3d.core.Tensor(np.concatenate(
            [np.broadcast_to(self.cam_pose[:3, 3].astype(np.float32), self._dirs.shape),
             self._dirs], axis=1).astype(np.float32))
        self._ideal = None
        self._objects = None
        self.__dict__.pop("_colour_views", None)

    def reset(self) -> None:
        """Forget the cached noise-free render (as after the camera moved)."""
        self._ideal = None
        self._objects = None

    def ideal(self) -> dict[str, np.ndarray]:
        """Noise-free render (cached): depth, labels, incidence angle, color."""
        if self._ideal is None:
            h, w = self.intrinsics.height, self.intrinsics.width
            ans = self._rc.cast_rays(self._rays, nthreads=thread_budget())
            t = ans["t_hit"].numpy()
            hit = np.isfinite(t)
            # Misses have the invalid id 2^32 - 1: clamp them onto the extra "no hit" entry.
            gid = np.minimum(ans["geometry_ids"].numpy(), np.uint32(len(self._geom_label) - 1))
            cos = np.abs(np.einsum("ij,ij->i", ans["primitive_normals"].numpy(),
                                   self._unit_dirs))
            level = (cos * np.float32(SHADE_LEVELS - 1)).astype(np.uint32)
            level += gid * np.uint32(SHADE_LEVELS)
            # Lambert shading, light at the camera; RGBA words gather faster than RGB rows.
            color = self._color_lut[level].view(np.uint8).reshape(-1, 4)[:, :3]
            theta = np.arccos(np.clip(cos, 0.0, 1.0)).astype(np.float32).reshape(h, w)
            self._ideal = {
                "depth": np.where(hit, t, np.nan).astype(np.float32).reshape(h, w),
                "t": t, "labels": self._geom_label[gid].reshape(h, w),
                "geometry": gid.reshape(h, w),
                "theta": theta,
                "lateral_sigma": lateral_sigma(theta),
                "color": color.reshape(h, w, 3),
            }
        return self._ideal

    def colour_view(self, offset: float) -> SceneRenderer:
        """This renderer from the colour camera, ``offset`` metres along the depth
        camera's +x axis (cached; it shares the scene): the ideal render, the object truth
        and the pose of a frame registered to that camera."""
        views = self.__dict__.setdefault("_colour_views", {})
        if offset not in views:
            view = copy.copy(self)
            view.__dict__.pop("_colour_views", None)
            pose = self.cam_pose.copy()
            pose[:3, 3] += offset * pose[:3, 0]
            view.set_camera(pose)
            views[offset] = view
        return views[offset]

    def shadow_mask(self, method: str, baseline: float) -> np.ndarray:
        """bool (H, W): pixels the projector cannot see (cached per method and baseline)."""
        key = f"shadow-{method}-{baseline}"
        ideal = self.ideal()
        if key not in ideal:
            depth = ideal["depth"]
            if method == "epipolar":
                ideal[key] = epipolar_shadows(depth, self.intrinsics.fx, baseline)
            else:
                ideal[key] = self._raycast_shadows(baseline)
        return ideal[key]

    def near_edges(self, jump: float, radius: int = 2) -> np.ndarray:
        """Flat indices of the pixels within ``radius`` px of a depth discontinuity (cached).

        Lateral noise is applied only there: it is the uncertainty of where an edge lies
        (Nguyen 2012 measure it on plane borders); inside a smooth surface the axial model,
        measured on planes, already holds all of the error.
        """
        key = f"near-edges-{jump}-{radius}"
        ideal = self.ideal()
        if key not in ideal:
            mask, _ = discontinuities(ideal["depth"], jump)
            ideal[key] = np.flatnonzero(dilate(mask, radius))
        return ideal[key]

    def _raycast_shadows(self, baseline: float) -> np.ndarray:
        """Exact shadows: a ray from the projector (camera origin + baseline·x axis) to
        every hit point; blocked before reaching it means no return."""
        from cells.o3d import open3d as o3d
        ideal = self.ideal()
        t = ideal["t"]
        valid = np.isfinite(t)
        origin = self.cam_pose[:3, 3].astype(np.float32)
        points = origin + self._dirs[valid] * t[valid, None]
        projector = (self.cam_pose[:3, 3] + baseline * self.cam_pose[:3, 0]).astype(np.float32)
        rays = np.empty((len(points), 6), np.float32)
        rays[:, :3] = projector
        rays[:, 3:] = points - projector  # t = 1 at the point itself
        blocked = self._rc.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=0.999,
                                           nthreads=thread_budget()).numpy().astype(bool)
        out = np.zeros(t.size, bool)
        out[np.flatnonzero(valid)] = blocked
        return out.reshape(ideal["depth"].shape)

    def objects(self) -> list[ObjectTruth]:
        """Per-object truth: pose in the camera frame, mesh, visible fraction (cached)."""
        if self._objects is None:
            self._objects = self._object_truth()
        return self._objects

    def _object_truth(self) -> list[ObjectTruth]:
        from cells.o3d import open3d as o3d
        ideal = self.ideal()
        labels = self.scene.labels()
        rays = self._rays.numpy()
        out = []
        for obj, mesh in zip(self.scene.objects, self.meshes):
            label = labels[obj.name]
            if label < 2:
                continue
            visible = int((ideal["labels"] == label).sum())
            alone = o3d.t.geometry.RaycastingScene()
            world = mesh.transformed(obj.matrix)
            add_to_raycasting(alone, world)
            region = self._bbox_pixels(world.vertices)
            covered = 0
            if region.size:
                t = alone.cast_rays(o3d.core.Tensor(rays[region]),
                                    nthreads=thread_budget())["t_hit"].numpy()
                covered = int(np.isfinite(t).sum())
            out.append(ObjectTruth(label, obj.model or obj.name, obj.category,
                                   self.world_to_cam @ obj.matrix, mesh,
                                   visible / covered if covered else 0.0, visible))
        return out

    def _bbox_pixels(self, world_vertices: np.ndarray) -> np.ndarray:
        """Flat indices of the pixels inside the image box of the vertices (in front)."""
        k = self.intrinsics
        cam = world_vertices @ self.world_to_cam[:3, :3].T + self.world_to_cam[:3, 3]
        cam = cam[cam[:, 2] > 1e-3]
        if not len(cam):
            return np.empty(0, np.intp)
        u = k.fx * cam[:, 0] / cam[:, 2] + k.cx
        v = k.fy * cam[:, 1] / cam[:, 2] + k.cy
        u0, u1 = int(max(np.floor(u.min()), 0)), int(min(np.ceil(u.max()), k.width - 1))
        v0, v1 = int(max(np.floor(v.min()), 0)), int(min(np.ceil(v.max()), k.height - 1))
        if u0 > u1 or v0 > v1:
            return np.empty(0, np.intp)
        rows, cols = np.mgrid[v0:v1 + 1, u0:u1 + 1]
        return (rows * k.width + cols).reshape(-1)

    def render(self, noise: KinectNoise, rng: np.random.Generator, index: int = 0,
               timestamp: float = 0.0, truth: bool = True) -> tuple[RGBDFrame,
                                                                    GroundTruth | None]:
        """One noisy frame and its ground truth (labels are 0 where depth is NaN)."""
        ideal = self.ideal()
        if self.scene.noise_scale != 1.0:  # the scene's own noise (domain randomization)
            noise = noise.model_copy(update={"scale": noise.scale * self.scene.noise_scale})
        # Effects are applied on the ideal pixel grid; lateral noise then moves readings
        # between neighbouring pixels (equivalent, as the noise is independent per pixel).
        noisy = apply_depth_noise(ideal["depth"], ideal["theta"], self.intrinsics.fx,
                                  noise, rng)
        if noise.shadows:
            noisy[self.shadow_mask(noise.shadow_method, noise.baseline)] = np.nan
        labels = ideal["labels"]
        if noise.lateral:
            near = self.near_edges(noise.edge_jump)
            sigma = ideal["lateral_sigma"]
            if noise.scale != 1.0:
                sigma = sigma * np.float32(noise.scale)
            src = resample_lateral(sigma, rng, near)
            moved = noisy.reshape(-1)[src]
            noisy.reshape(-1)[near] = moved
            labels = labels.copy()
            labels.reshape(-1)[near] = labels.reshape(-1)[src]
        if self._geom_reflectance.min() < 1 or self._geom_shiny.any():
            gid = ideal["geometry"]
            noisy[infrared_dropout(noisy, ideal["theta"], self._geom_reflectance[gid],
                                   self._geom_shiny[gid], rng)] = np.nan
        view = self
        if noise.registered:
            noisy, labels = register_to_colour(noisy, labels, self.intrinsics.fx,
                                               noise.colour_offset)
            view = self.colour_view(noise.colour_offset)
        frame = RGBDFrame(noisy, self.intrinsics, view.ideal()["color"], view.cam_pose,
                          timestamp, index)
        if not truth:
            return frame, None
        out_labels = np.where(np.isfinite(noisy), labels, 0).astype(np.uint32)
        gt = GroundTruth(out_labels, view.objects(), view.ideal()["depth"],
                         self.scene.model_dump(mode="json"), view.cam_pose.copy())
        return frame, gt


def render_scene(scene: Scene, noise: KinectNoise | None = None, seed: int = 0,
                 **kwargs: Any) -> tuple[RGBDFrame, GroundTruth | None]:
    """Convenience: render one frame of ``scene`` with noise drawn from ``seed``."""
    return SceneRenderer(scene).render(noise or KinectNoise(), np.random.default_rng(seed),
                                       **kwargs)
