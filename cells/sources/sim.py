"""The simulated Kinect: seeded procedural scenes rendered with the Kinect v1 error model."""

from __future__ import annotations

import numpy as np

from cells.sim.families import make_scene
from cells.sim.kinect_model import KinectNoise, OdometryNoise, odometry_poses
from cells.sim.render import SceneRenderer
from cells.sim.scene import Scene
from cells.sources.base import FrameSource, Sample


class SimSource(FrameSource):
    """Frames of scene ``seed + k`` (k = 0, 1, …), ``frames_per_scene`` noisy frames each.

    Scene k is generated from (family, seed + k); frame j of it draws its noise from the
    seed sequence (seed + k, j), so any frame is reproducible on its own. With
    ``scene_files`` the listed scene descriptions are rendered instead. A scene with a
    ``trajectory`` moves the camera along it (frame j: pose j); the frames then carry
    drifting odometry as their pose (``odometry``), the truth the true pose. With
    ``bin_models`` (a model database) the bins hold its models (``model_parts``).
    """

    def __init__(self, family: str, seed: int, scenes: int | None, frames_per_scene: int,
                 noise: KinectNoise, truth: bool = True, scene_files: list[str] | None = None,
                 width: int = 640, height: int = 480, rate: float = 30.0,
                 odometry: OdometryNoise | None = None, bin_models: str | None = None):
        self.family, self.seed, self.scenes = family, seed, scenes
        self.frames_per_scene, self.noise, self.truth = frames_per_scene, noise, truth
        self.scene_files = scene_files
        self.width, self.height, self.rate = width, height, rate
        self.odometry = odometry or OdometryNoise()
        self._renderer: tuple[int, SceneRenderer] | None = None
        self._odometry: np.ndarray | None = None
        self._loaded: list[Scene] = []
        self.bin_models = bin_models
        self._parts: dict | None = None

    def open(self) -> None:
        if self.bin_models is not None:
            from cells.sim.model_parts import database_parts
            self._parts = database_parts(self.bin_models)
        if self.scene_files:
            self._loaded = [Scene.load(f) for f in self.scene_files]
            self.scenes = len(self._loaded)

    def count(self) -> int | None:
        return None if self.scenes is None else self.scenes * self.frames_per_scene

    def scene(self, k: int) -> Scene:
        scene = self._loaded[k] if self._loaded else make_scene(self.family, self.seed + k,
                                                                self._parts)
        if (scene.camera.width, scene.camera.height) != (self.width, self.height):
            cam = scene.camera.model_copy(update={
                "width": self.width, "height": self.height,
                "focal": scene.camera.focal * self.width / scene.camera.width})
            scene = scene.model_copy(update={"camera": cam})
        return scene

    def read(self, index: int) -> Sample:
        n = self.count()
        if n is not None and index >= n:
            raise IndexError(index)
        k, j = divmod(index, self.frames_per_scene)
        if self._renderer is None or self._renderer[0] != k:
            scene = self.scene(k)
            self._renderer = (k, SceneRenderer(scene))
            self._odometry = None
            if scene.trajectory:
                truth_poses = np.asarray(scene.trajectory, np.float64)
                self._odometry = odometry_poses(truth_poses, self.odometry,
                                                np.random.default_rng([self.seed + k, 7]))
        renderer = self._renderer[1]
        trajectory = renderer.scene.trajectory
        if trajectory:
            renderer.set_camera(np.asarray(trajectory[j % len(trajectory)]))
        rng = np.random.default_rng([self.seed + k, j])
        frame, truth = renderer.render(self.noise, rng, index=index,
                                       timestamp=index / self.rate, truth=self.truth)
        if self._odometry is not None:
            frame.pose = self._odometry[j % len(self._odometry)].copy()
        cloud = frame.to_cloud(None if truth is None else truth.labels)
        return Sample(frame, cloud, truth, frame.timestamp)
