"""Live frames from ROS 2 topics over Zenoh (``rmw_zenoh``'s wire format): a
``sensor_msgs/PointCloud2`` (organized or not), or a depth ``Image`` with its ``CameraInfo``
and an optional colour ``Image`` matched by timestamp; the camera pose from ``/tf`` and
``/tf_static`` when a world frame is named.

The newest ``queue`` messages wait in a drop-oldest buffer: when the graph falls behind
the sensor, the oldest are dropped and counted, never queued without bound. A bad message
(CDR that does not decode, a PointCloud2 whose fields or sizes lie, a type-hash mismatch,
a missing transform) is skipped with one warning per kind and a count; the source goes on
to the next message.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cells.errors import DataError
from cells.ros import messages, wire
from cells.ros.node import Participant, Received, Subscription, acquire, release
from cells.ros.tf import TransformTree
from cells.sources.base import FrameSource, Sample, frame_from_cloud
from cells.types import PointCloud, RGBDFrame
from graphkit import Interrupted

POLL_S = 0.05  # how often a waiting read checks for a stop


class Ros2Source(FrameSource):
    """Frames from a live ROS 2 topic; sequential, endless (``count`` is None)."""

    live = True

    def __init__(self, params: Any, stop_requested: Callable[[], bool] = lambda: False):
        p = params
        self.settings = p.ros2.settings()
        self.remap = dict(p.ros2.remap)
        self.topic_name = p.topic or "/camera/depth/points"
        self.info_name, self.color_name = p.info_topic, p.color_topic
        self.world_frame, self.camera_frame = p.world_frame, p.camera_frame
        self.queue, self.timeout = p.queue, p.timeout
        self.sync_s = p.sync_tolerance
        self.stop_requested = stop_requested
        self.node: Participant | None = None
        self._subs: list[Subscription] = []
        self._main: Subscription | None = None
        self._info: Any = None
        self._colors: Subscription | None = None
        self._tf = TransformTree()
        self.origin_ns: int | None = None
        self.wait_ns = 0
        self.got_ns = 0  # when the graph took the last message (wall clock ns)

    # -- set-up ---------------------------------------------------------------------------
    def open(self) -> None:
        node = self.node = acquire(self.settings)
        try:
            topic = node.topic(self.topic_name, self.remap)
            depth_mode = self.info_name is not None
            kind = messages.IMAGE if depth_mode else messages.CLOUD
            self._main = self._subscribe(topic, kind, wire.SENSOR_QOS, self.queue)
            if depth_mode:
                self._info_sub = self._subscribe(node.topic(self.info_name, self.remap),
                                                 messages.INFO, wire.SENSOR_QOS, 1)
            if self.color_name is not None:
                if not depth_mode:
                    raise DataError("'color_topic' goes with depth images ('info_topic'); "
                                    "a PointCloud2 carries its own colours")
                self._colors = self._subscribe(node.topic(self.color_name, self.remap),
                                               messages.IMAGE, wire.SENSOR_QOS, 30)
            if self.world_frame is not None:
                self._subscribe(node.topic("/tf", self.remap), messages.TF,
                                wire.Qos(depth=100), 1, self._take_tf)
                self._subscribe(node.topic("/tf_static", self.remap), messages.TF,
                                wire.STATIC_QOS, 1, self._take_static, history=True)
        except Exception:
            self.close()
            raise

    def _subscribe(self, topic: str, msgtype: str, qos: wire.Qos, depth: int,
                   on_sample: Callable[[Received], None] | None = None,
                   history: bool = False) -> Subscription:
        sub = Subscription(self.node, topic, msgtype, qos, depth, history, on_sample)
        self._subs.append(sub)
        return sub

    def _take_static(self, sample: Received) -> None:
        self._take_tf(sample, static=True)

    def _take_tf(self, sample: Received, static: bool = False) -> None:
        try:
            self._tf.add(messages.deserialize(sample.payload, messages.TF), static)
        except DataError as err:
            self.node.problems.add("tf-bad", f"a /tf message is unusable ({err}); its "
                                   "other transforms are kept")

    # -- frames ---------------------------------------------------------------------------
    def count(self) -> int | None:
        return None

    def counts(self) -> tuple[int, int, int]:
        """Messages on the main topic: received, dropped oldest-first (the graph fell
        behind), and lost on the way (gaps in the publishers' sequence numbers)."""
        buf = self._main.buffer
        return buf.received, buf.dropped, self._main.lost

    def problems(self) -> list[tuple[str, int]]:
        return self.node.problems.new_since_last() if self.node else []

    def read(self, index: int) -> Sample:
        """The next good message; IndexError after ``timeout`` s without one. Sets
        ``wait_ns``: how long it waited for the message (not processing)."""
        start = idle_from = time.perf_counter_ns()
        while True:
            if self.stop_requested():
                raise Interrupted
            item = self._main.buffer.get(POLL_S)
            if item is None:
                idle = (time.perf_counter_ns() - idle_from) * 1e-9
                if self.timeout is not None and idle >= self.timeout:
                    raise IndexError(index)
                continue
            self.wait_ns = time.perf_counter_ns() - start
            self.got_ns = time.time_ns()
            try:
                return self._sample(item, index)
            except DataError as err:
                kind, _, text = str(err).partition("|")
                if not text:
                    kind, text = "bad", str(err)
                self.node.problems.add(f"{kind}:{self._main.topic}",
                                       f"{self._main.topic}: {text}; frame skipped")
                idle_from = time.perf_counter_ns()

    def _sample(self, item: Received, index: int) -> Sample:
        topic = self._main.topic
        try:
            msg = messages.deserialize(item.payload, self._main.msgtype)
        except DataError as err:
            raise DataError(f"cdr|malformed CDR message: {err}") from err
        stamp_ns = messages.stamp_of(msg, item.attachment.stamp_ns)
        self.origin_ns = item.attachment.stamp_ns
        if self._main.msgtype == messages.CLOUD:
            try:
                cloud = messages.cloud_from_msg(msg)
            except DataError as err:
                raise DataError(f"cloud|PointCloud2 inconsistent: {err}") from err
            frame = self._cloud_frame(cloud, stamp_ns, index)
        else:
            frame = self._depth_frame(msg, stamp_ns, index, topic)
            cloud = frame.to_cloud()
        if frame is not None:
            frame.stamp_ns = stamp_ns
        if self.world_frame is not None:
            camera = self.camera_frame or msg.header.frame_id
            pose = self._pose(camera, stamp_ns)
            if pose is None:
                raise DataError(f"tf|no transform from '{camera}' to '{self.world_frame}' "
                                f"on /tf or /tf_static (frames known: "
                                f"{sorted(self._tf.frames()) or 'none'})")
            if frame is not None:
                frame.pose = pose
        return Sample(frame, cloud, None, stamp_ns * 1e-9)

    def _pose(self, camera: str, stamp_ns: int, wait_s: float = 0.1) -> np.ndarray | None:
        """The camera pose at the frame's stamp, waiting briefly for a transform that
        has not arrived yet."""
        deadline = time.monotonic() + wait_s
        while True:
            pose = self._tf.pose(self.world_frame, camera, stamp_ns)
            if pose is not None or time.monotonic() >= deadline:
                return pose
            time.sleep(0.005)

    @staticmethod
    def _cloud_frame(cloud: PointCloud, stamp_ns: int, index: int) -> RGBDFrame | None:
        """As the file backends make it: depth = z, intrinsics fitted to the cloud."""
        return frame_from_cloud(cloud, index, stamp_ns * 1e-9)

    def _depth_frame(self, msg: Any, stamp_ns: int, index: int, topic: str) -> RGBDFrame:
        try:
            depth = messages.depth_from_msg(msg)
        except DataError as err:
            raise DataError(f"image|depth Image inconsistent: {err}") from err
        info = self._info_sub.buffer.newest()
        if info is None:
            raise DataError(f"info|no CameraInfo on {self._info_sub.topic} yet")
        try:
            k = messages.intrinsics_from_msg(messages.deserialize(info.payload,
                                                                  messages.INFO))
        except DataError as err:
            raise DataError(f"info|CameraInfo unusable: {err}") from err
        if (k.width, k.height) != depth.shape[::-1]:
            raise DataError(f"info|CameraInfo is {k.width}x{k.height}, the depth image "
                            f"{depth.shape[1]}x{depth.shape[0]}")
        color = self._color(stamp_ns, depth.shape) if self._colors is not None else None
        return RGBDFrame(depth, k, color, None, stamp_ns * 1e-9, index)

    def _color(self, stamp_ns: int, shape: tuple[int, int]) -> np.ndarray | None:
        """The colour image whose stamp is nearest the depth's, within the tolerance,
        waiting briefly for one that has not arrived yet."""
        deadline = time.monotonic() + max(self.sync_s, 0.02)
        while True:
            best, gap = None, None
            for item in self._colors.buffer.snapshot():
                d = abs(messages.cdr_stamp(item.payload, item.attachment.stamp_ns)
                        - stamp_ns)
                if gap is None or d < gap:
                    best, gap = item, d
            if best is not None and gap <= self.sync_s * 1e9:
                try:
                    color = messages.color_from_msg(messages.deserialize(best.payload,
                                                                         messages.IMAGE))
                except DataError as err:
                    raise DataError(f"color|colour Image unusable: {err}") from err
                if color.shape[:2] != shape:
                    raise DataError(f"color|colour image is {color.shape[1]}x"
                                    f"{color.shape[0]}, depth {shape[1]}x{shape[0]}")
                return color
            if time.monotonic() >= deadline:
                raise DataError(f"color|no colour image within {self.sync_s * 1e3:.0f} ms "
                                "of the depth image's stamp")
            time.sleep(0.002)

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self._subs = []
        if self.node is not None:
            release(self.node)
            self.node = None
