"""ROS bags (ROS 1 ``.bag``, ROS 2 ``.db3``/``.mcap`` folders) through ``rosbags``: no ROS
install needed. Plays ``sensor_msgs/PointCloud2``, or a depth ``sensor_msgs/Image``
(16UC1 millimetres or 32FC1 metres) with its ``sensor_msgs/CameraInfo``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cells.errors import DataError
from cells.ros.messages import (
    CLOUD,
    IMAGE,
    INFO,
    cloud_from_msg,
    depth_from_msg,
    intrinsics_from_msg,
    stamp_of,
)
from cells.sources.base import FrameSource, Sample, frame_from_cloud
from cells.types import GroundTruth, Intrinsics, RGBDFrame


class RosbagSource(FrameSource):
    """Frames from one topic of a bag, in recorded order (sequential access)."""

    def __init__(self, path: str | None, topic: str | None = None,
                 info_topic: str | None = None):
        if path is None:
            raise DataError("the rosbag backend needs 'path': a .bag file or a ROS 2 bag "
                            "folder")
        self.path = Path(path)
        self.topic, self.info_topic = topic, info_topic
        self._reader: Any = None
        self._iter: Iterator[Any] | None = None
        self._next = 0
        self._count = 0
        self._kind = ""
        self._intrinsics: Intrinsics | None = None

    def open(self) -> None:
        from rosbags.highlevel import AnyReader
        if not self.path.exists():
            raise DataError(f"bag '{self.path}' does not exist")
        if self.path.is_file():
            from cells.io.bag_check import check_ros1_bag
            check_ros1_bag(self.path)  # lengths the file cannot hold, before rosbags
        try:
            reader = AnyReader([self.path])
            reader.open()
        except Exception as err:  # rosbags raises its own family for corrupt bags
            raise DataError(f"{self.path}: not a readable ROS bag ({type(err).__name__}: "
                            f"{err})") from err
        self._reader = reader
        conns = self._reader.connections
        by_topic = {c.topic: c for c in conns}
        if self.topic is not None:
            if self.topic not in by_topic:
                raise DataError(f"{self.path}: no topic '{self.topic}'; topics: "
                                + ", ".join(f"{c.topic} ({c.msgtype})" for c in conns))
            chosen = by_topic[self.topic]
        else:
            chosen = next((c for c in conns if c.msgtype == CLOUD), None) or next(
                (c for c in conns if c.msgtype == IMAGE), None)
            if chosen is None:
                raise DataError(f"{self.path}: no PointCloud2 or Image topic; topics: "
                                + ", ".join(f"{c.topic} ({c.msgtype})" for c in conns))
        if chosen.msgtype not in (CLOUD, IMAGE):
            raise DataError(f"{self.path}: topic '{chosen.topic}' is {chosen.msgtype}, not "
                            "PointCloud2 or Image")
        self._kind = chosen.msgtype
        self._conn = chosen
        self._count = chosen.msgcount
        if self._kind == IMAGE:
            infos = [c for c in conns if c.msgtype == INFO and (
                self.info_topic is None or c.topic == self.info_topic)]
            if not infos:
                raise DataError(f"{self.path}: depth images on '{chosen.topic}' need a "
                                "CameraInfo topic for the intrinsics; none found")
            for conn, _t, raw in self._reader.messages(connections=[infos[0]]):
                try:
                    self._intrinsics = intrinsics_from_msg(self._reader.deserialize(
                        raw, conn.msgtype))
                except DataError as err:
                    raise DataError(f"{self.path}: {conn.topic}: {err}") from err
                break
        self._restart()

    def _restart(self) -> None:
        self._iter = iter(self._reader.messages(connections=[self._conn]))
        self._next = 0

    def count(self) -> int:
        return self._count

    def read(self, index: int) -> Sample:
        if index < self._next:
            self._restart()
        while True:
            try:
                conn, t_ns, raw = next(self._iter)
            except StopIteration:
                raise IndexError(index) from None
            except Exception as err:  # a corrupt chunk or index
                raise DataError(f"{self.path}: message {self._next} is unreadable "
                                f"({type(err).__name__}: {err})") from err
            i = self._next
            self._next += 1
            if i == index:
                break
        try:
            msg = self._reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise DataError(f"{self.path}: message {index} on {conn.topic} does not decode "
                            f"as {conn.msgtype} ({type(err).__name__}: {err})") from err
        stamp = stamp_of(msg, t_ns) * 1e-9
        try:
            decoded = cloud_from_msg(msg) if self._kind == CLOUD else depth_from_msg(msg)
        except (DataError, ValueError, TypeError, IndexError, AttributeError) as err:
            raise DataError(f"{self.path}: message {index} on {conn.topic} is not a "
                            f"consistent {conn.msgtype} ({type(err).__name__}: {err})"
                            ) from err
        return self._sample(decoded, index, stamp)

    def _sample(self, decoded: Any, index: int, stamp: float) -> Sample:
        """The sample of a decoded message: a PointCloud, or depth (H, W) metres."""
        if self._kind == CLOUD:
            cloud = decoded
            truth = GroundTruth(cloud.labels) if cloud.labels is not None else None
            return Sample(frame_from_cloud(cloud, index, stamp), cloud, truth, stamp)
        depth = decoded
        k = self._intrinsics
        if (k.width, k.height) != depth.shape[::-1]:
            raise DataError(f"{self.path}: CameraInfo is {k.width}x{k.height}, depth "
                            f"images are {depth.shape[1]}x{depth.shape[0]}")
        frame = RGBDFrame(depth, k, None, None, stamp, index)
        return Sample(frame, frame.to_cloud(), None, stamp)

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()
