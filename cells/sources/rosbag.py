"""ROS bags (ROS 1 ``.bag``, ROS 2 ``.db3``/``.mcap`` folders) through ``rosbags``: no ROS
install needed. Plays ``sensor_msgs/PointCloud2``, or a depth ``sensor_msgs/Image``
(16UC1 millimetres or 32FC1 metres) with its ``sensor_msgs/CameraInfo``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cells.errors import DataError
from cells.io.pcd import unpack_rgb
from cells.sources.base import FrameSource, Sample, frame_from_cloud
from cells.types import GroundTruth, Intrinsics, PointCloud, RGBDFrame

CLOUD = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
# sensor_msgs/PointField datatypes
_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def cloud_from_msg(msg: Any) -> PointCloud:
    """Decode a PointCloud2 message: x/y/z, rgb or rgba, normals, label; organized when
    ``height > 1``."""
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if f.datatype not in _FIELD_TYPES:
            raise DataError(f"PointCloud2 field '{f.name}' has unknown datatype {f.datatype}")
        names.append(f.name)
        formats.append((endian + _FIELD_TYPES[f.datatype], (f.count,)) if f.count > 1
                       else endian + _FIELD_TYPES[f.datatype])
        offsets.append(f.offset)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                      "itemsize": msg.point_step})
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.row_step * h > data.size or msg.point_step * w > msg.row_step:
        raise DataError(f"PointCloud2 of {w}x{h} points needs {msg.row_step * h} bytes; "
                        f"the message has {data.size}")
    rows = np.lib.stride_tricks.as_strided(data, (h, msg.row_step), (msg.row_step, 1))
    pts = np.stack([rows[r, : w * msg.point_step].view(dtype) for r in range(h)])
    missing = {"x", "y", "z"} - set(names)
    if missing:
        raise DataError(f"PointCloud2 has no {'/'.join(sorted(missing))} field")
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], -1).astype(np.float32)
    colors = next((unpack_rgb(pts[k].astype(pts[k].dtype.newbyteorder("=")).reshape(-1))
                   .reshape(h, w, 3) for k in ("rgb", "rgba") if k in names), None)
    normals = (np.stack([pts["normal_x"], pts["normal_y"], pts["normal_z"]], -1)
               if {"normal_x", "normal_y", "normal_z"} <= set(names) else None)
    labels = pts["label"].astype(np.uint32) if "label" in names else None
    if h == 1:
        return PointCloud(xyz[0], None if colors is None else colors[0],
                          None if normals is None else normals[0],
                          None if labels is None else labels[0])
    return PointCloud(xyz, colors, normals, labels)


def depth_from_msg(msg: Any) -> np.ndarray:
    """Decode a depth Image (16UC1 mm, 32FC1 m) to (H, W) float32 metres, NaN for none."""
    h, w, enc = int(msg.height), int(msg.width), msg.encoding.upper()
    kinds = {"16UC1": np.uint16, "MONO16": np.uint16, "32FC1": np.float32}
    if enc not in kinds:
        raise DataError(f"depth Image encoding '{msg.encoding}' is not 16UC1 or 32FC1")
    dt = np.dtype(kinds[enc]).newbyteorder(">" if msg.is_bigendian else "<")
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.step * h > data.size or msg.step < w * dt.itemsize:
        raise DataError(f"depth Image {w}x{h} ({msg.encoding}) needs {msg.step * h} bytes; "
                        f"the message has {data.size}")
    rows = data[: msg.step * h].reshape(h, msg.step)[:, : w * dt.itemsize]
    raw = np.ascontiguousarray(rows).view(dt).reshape(h, w)
    if dt.kind == "u":
        return np.where(raw > 0, raw.astype(np.float32) / 1000.0, np.nan).astype(np.float32)
    out = raw.astype(np.float32)
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def intrinsics_from_msg(msg: Any) -> Intrinsics:
    k = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, dtype=np.float64)
    return Intrinsics(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]),
                      float(k[5]))


def _stamp(msg: Any, fallback_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):
        s = header.stamp
        sec = getattr(s, "sec", None)
        nsec = getattr(s, "nanosec", None)
        if sec is not None and nsec is not None:
            return sec + nsec * 1e-9
    return fallback_ns * 1e-9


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
                self._intrinsics = intrinsics_from_msg(self._reader.deserialize(
                    raw, conn.msgtype))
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
        stamp = _stamp(msg, t_ns)
        try:
            return self._sample(msg, index, stamp)
        except (ValueError, TypeError, IndexError, AttributeError) as err:
            raise DataError(f"{self.path}: message {index} on {conn.topic} is not a "
                            f"consistent {conn.msgtype} ({type(err).__name__}: {err})"
                            ) from err

    def _sample(self, msg: Any, index: int, stamp: float) -> Sample:
        if self._kind == CLOUD:
            cloud = cloud_from_msg(msg)
            truth = GroundTruth(cloud.labels) if cloud.labels is not None else None
            return Sample(frame_from_cloud(cloud, index, stamp), cloud, truth, stamp)
        depth = depth_from_msg(msg)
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
