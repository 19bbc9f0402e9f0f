"""``KinectSource``: the one source cell every pipeline starts from, with a ``backend`` param.

Backends: ``sim`` (default: simulated Kinect v1 with ground truth), ``pcd``, ``ply``,
``rgbd`` (depth PNG folders), ``rosbag`` (ROS 1/2 bags), ``dataset`` (folders written by
``tools/make_dataset.py``), ``freenect`` (a live Kinect v1), ``ros2`` (live ROS 2 topics
over Zenoh). Under ``graphkit run --live`` a recorded or simulated backend is fed as a
sensor: at its pace, the oldest frames dropped when the graph falls behind. Every shipped
graph names this cell ``kinect``, so ``--set kinect.backend=pcd --set kinect.path=FILE``
works on all of them.
"""

from __future__ import annotations

import time
from typing import Any, Literal

import pydantic
from pydantic import Field

from cells.ros.params import NodeParams
from cells.sim.kinect_model import KinectNoise, OdometryNoise
from cells.sources.base import FrameSource
from cells.types import GroundTruth, PointCloud, RGBDFrame
from graphkit import Cell, EndOfStream, Output, Params, Seekable

Backend = Literal["sim", "pcd", "ply", "rgbd", "rosbag", "dataset", "freenect", "ros2"]
# the params that only some backends read (backend, loop, realtime and rate: all of them)
BACKEND_PARAMS: dict[str, set[str]] = {
    "sim": {"family", "seed", "scenes", "frames_per_scene", "scene_file", "noise", "odometry",
            "width", "height", "truth", "bin_models"},
    "pcd": {"path"}, "ply": {"path"}, "dataset": {"path"},
    "rgbd": {"path", "depth_scale", "intrinsics"},
    "rosbag": {"path", "topic", "info_topic"},
    "freenect": {"device"},
    "ros2": {"topic", "info_topic", "color_topic", "world_frame", "camera_frame",
             "timeout", "sync_tolerance", "ros2"},
}
FILE_BACKENDS = tuple(b for b, names in BACKEND_PARAMS.items() if "path" in names)


class KinectParams(Params):
    backend: Backend = Field("sim", description="Where frames come from.")
    path: str | list[str] | None = Field(
        None, description="pcd/ply: files, folders or globs (or a list); rgbd: a folder; "
        "rosbag: a .bag file or ROS 2 bag folder; dataset: a dataset folder. Relative to "
        "the working directory.")
    loop: bool = Field(False, description="Start again after the last frame.")
    realtime: bool = Field(False, description="Pace frames at their recorded times (or "
                           "'rate' when unknown) instead of as fast as possible.")
    rate: float = Field(30.0, gt=0, description="Frames per second for realtime playback "
                        "when the data has no timestamps, and for sim timestamps.")
    family: Literal["tabletop", "tabletop_wide", "bin", "bin_wide", "occlusion",
                    "occlusion_wide", "office", "office_wide", "office_tour"] = Field(
        "tabletop", description="sim: scene family.")
    seed: int = Field(0, ge=0, description="sim: seed of the first scene.")
    scenes: int | None = Field(10, ge=1, description="sim: number of scenes (null: endless).")
    frames_per_scene: int = Field(1, ge=1, description="sim: noisy frames of each scene.")
    scene_file: str | list[str] | None = Field(None, description="sim: render these scene "
                                               "files (JSON/YAML) instead of generating.")
    noise: KinectNoise = Field(default_factory=KinectNoise,
                               description="sim: Kinect v1 error model switches.")
    odometry: OdometryNoise = Field(default_factory=OdometryNoise,
                                    description="sim: odometry drift of scenes with a "
                                    "trajectory (office_tour).")
    width: int = Field(640, ge=16, le=4096, description="sim: image width (px).")
    height: int = Field(480, ge=16, le=4096, description="sim: image height (px).")
    truth: bool = Field(True, description="sim: compute ground truth.")
    bin_models: str | None = Field(None, description="sim, family bin or bin_wide: fill "
                                   "the bins with the models of this model database "
                                   "(graphkit models add …) instead of the simulator's "
                                   "parts.")
    depth_scale: float | Literal["mm", "tum"] = Field(
        "mm", description="rgbd: depth PNG units: 'mm' (1/1000 m), 'tum' (1/5000 m) or "
        "units per metre.")
    intrinsics: str | None = Field(None, description="rgbd: intrinsics JSON path or "
                                   "'kinect_v1' (default: <folder>/intrinsics.json).")
    topic: str | None = Field(None, description="rosbag: PointCloud2 or depth Image topic "
                              "(default: the first one found); ros2: the topic to "
                              "subscribe to (default /camera/depth/points; a depth Image "
                              "when info_topic is given).")
    info_topic: str | None = Field(None, description="rosbag: CameraInfo topic for depth "
                                   "images (default: the first one); ros2: the "
                                   "CameraInfo of the depth images on 'topic'.")
    device: int = Field(0, ge=0, description="freenect: device index.")
    color_topic: str | None = Field(None, description="ros2: colour Image matched to each "
                                    "depth image by timestamp.")
    world_frame: str | None = Field(None, description="ros2: take the camera pose in this "
                                    "tf frame (map, odom) from /tf and /tf_static.")
    camera_frame: str | None = Field(None, description="ros2: the camera's tf frame "
                                     "(default: the message header's frame_id).")
    queue: int = Field(1, ge=1, le=1000, description="Frames waiting for the graph when it "
                       "falls behind a live source (ros2, or any backend under --live); "
                       "older ones are dropped.")
    timeout: float | None = Field(None, gt=0, description="ros2: end the stream after this "
                                  "many seconds without a message (default: wait).")
    sync_tolerance: float = Field(0.02, ge=0, description="ros2: largest stamp difference "
                                  "(s) between a depth image and its colour image.")
    ros2: NodeParams = Field(default_factory=NodeParams, description="ros2: the ROS 2 node "
                             "and its Zenoh session.")

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> KinectParams:
        if self.backend in FILE_BACKENDS and self.path is None:
            raise ValueError(f"backend '{self.backend}' needs 'path'")
        if self.backend == "ros2":
            from cells.ros.wire import check_name
            for name in (self.topic, self.info_topic, self.color_topic):
                if name is not None:
                    check_name(name)
        if self.bin_models is not None and self.family not in ("bin", "bin_wide"):
            raise ValueError(f"'bin_models' fills simulated bins: it needs family 'bin' or "
                             f"'bin_wide', not '{self.family}'")
        return self

    @classmethod
    def _is_default(cls, name: str, value: Any) -> bool:
        default = cls.model_fields[name].get_default(call_default_factory=True)
        if isinstance(default, pydantic.BaseModel) and isinstance(value, dict):
            try:
                value = type(default).model_validate(value)
            except pydantic.ValidationError:
                return False
        return bool(value == default)

    @classmethod
    def inapplicable(cls, values: Any) -> dict[str, tuple[str, str]]:
        """The given params that belong to other backends than ``backend``'s, unless at
        their defaults (a full dump of the params loads again)."""
        backend = values.get("backend", "sim")
        if backend not in BACKEND_PARAMS:  # not a backend: validation says so
            return {}
        out = {}
        for name, value in values.items():
            owners = [b for b, names in BACKEND_PARAMS.items() if name in names]
            if owners and backend not in owners and not cls._is_default(name, value):
                out[name] = (f"does not apply to backend '{backend}' (it is for "
                             f"{' and '.join(owners)})", "backend")
        return out



def make_backend(p: KinectParams) -> FrameSource:
    """The backend object for validated params (no I/O until ``open``)."""
    if p.backend == "sim":
        from cells.sources.sim import SimSource
        files = [p.scene_file] if isinstance(p.scene_file, str) else p.scene_file
        return SimSource(p.family, p.seed, p.scenes, p.frames_per_scene, p.noise, p.truth,
                         files, p.width, p.height, p.rate, p.odometry, p.bin_models)
    if p.backend == "pcd":
        from cells.sources.files import PcdSource
        return PcdSource(p.path)
    if p.backend == "ply":
        from cells.sources.files import PlySource
        return PlySource(p.path)
    if p.backend == "rgbd":
        from cells.sources.rgbd import RgbdFolderSource
        return RgbdFolderSource(_one(p), p.depth_scale, p.intrinsics)
    if p.backend == "rosbag":
        from cells.sources.rosbag import RosbagSource
        return RosbagSource(_one(p), p.topic, p.info_topic)
    if p.backend == "dataset":
        from cells.sources.dataset import DatasetSource
        return DatasetSource(_one(p))
    if p.backend == "ros2":
        from cells.sources.ros2 import Ros2Source
        return Ros2Source(p)
    from cells.sources.freenect import FreenectSource
    return FreenectSource(p.device)


def _one(p: KinectParams) -> str:
    if isinstance(p.path, list):
        if len(p.path) != 1:
            raise ValueError(f"backend '{p.backend}' takes one path; got {len(p.path)}")
        return p.path[0]
    return p.path


class KinectSource(Cell, Seekable):
    """Frames from a (simulated, recorded or live) Kinect v1, with ground truth if known."""

    outputs = (
        Output("frame", RGBDFrame | None, "depth (H, W) float32 m, color, intrinsics, pose; "
               "None for an unorganized cloud"),
        Output("cloud", PointCloud, "organized (H, W, 3) float32 m in the camera frame "
               "(NaN: no return), or unorganized (N, 3) for unorganized files"),
        Output("truth", GroundTruth | None, "labels (0 none, 1 plane, ≥2 objects), object "
               "poses, meshes; None when unknown"),
    )
    Params = KinectParams

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._backend: FrameSource | None = None
        self._index = 0
        self._emitted = 0
        self._t0: float | None = None
        self._first_stamp: float | None = None

    def start(self) -> None:
        backend = make_backend(self.params)
        stop = (lambda: self.context.stop_requested) if self.context else (lambda: False)
        if getattr(backend, "live", False):
            backend.stop_requested = stop
        elif self.context is not None and self.context.live:
            from cells.sources.live import LiveFeed
            backend = LiveFeed(backend, self.params.rate, self.params.queue,
                               self.params.loop, stop)
        self._backend = backend
        self._backend.open()
        self._index = self._emitted = 0
        self._t0 = self._first_stamp = None

    @property
    def live(self) -> bool:
        """Whether frames arrive as from a sensor (ros2, or any backend under --live)."""
        return bool(getattr(self._backend, "live", False))

    def process(self) -> dict[str, Any]:
        backend = self._backend
        n = backend.count()
        if n is not None and self._index >= n:
            if not self.params.loop or n == 0:
                raise EndOfStream
            self._index = 0
        try:
            sample = backend.read(self._index)
        except IndexError:
            raise EndOfStream from None
        finally:
            self._report(backend)
        self._index += 1
        if self.params.realtime and not self.live:
            self._pace(sample.timestamp)
        self._emitted += 1
        return {"frame": sample.frame, "cloud": sample.cloud, "truth": sample.truth}

    def _report(self, backend: FrameSource) -> None:
        """Bad input the backend skipped becomes warnings (one per kind, counted); a live
        backend's counts and the frame's origin go to the run's live stats."""
        for message, n in backend.problems():
            for _ in range(n):
                self.warn(message)
        if self.live and self.context is not None:
            self.context.live_stats.count(*backend.counts())
            self.context.frame_origin_ns = backend.origin_ns

    # -- frame addressing (used by schedulers that spread frames over workers) ----------
    def frame_count(self) -> int | None:
        """Frames this source will give (None: endless or unknown; loop counts once)."""
        if self._backend is None:
            raise RuntimeError("frame_count() needs start() first")
        if (self.params.backend in ("rosbag", "freenect", "ros2") or self.params.loop
                or self.live):
            return None  # read in order only, or endless
        return self._backend.count()

    def seek(self, index: int) -> None:
        """Make the next ``process`` return frame ``index``."""
        self._index = index

    def _pace(self, stamp: float | None) -> None:
        now = time.monotonic()
        if self._t0 is None:
            self._t0, self._first_stamp = now, stamp
            return
        if stamp is not None and self._first_stamp is not None and stamp >= self._first_stamp:
            due = self._t0 + (stamp - self._first_stamp)
        else:
            due = self._t0 + self._emitted / self.params.rate
        if due > now:
            time.sleep(due - now)

    def stop(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None
