"""Organized clouds written as ``sensor_msgs/PointCloud2`` messages into a ROS 1 bag or a
ROS 2 bag folder through ``rosbags``: the recordings the rosbag backend plays back, made
without ROS (test data, fuzzing seeds)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

TOPIC = "/camera/depth/points"
FIRST_STAMP_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_000_000  # 30 Hz


def cloud_message(typestore: Any, points: np.ndarray, rgb: np.ndarray, stamp_ns: int,
                  ros1: bool) -> Any:
    """A PointCloud2 of ``points`` (H, W, 3) float32 metres and ``rgb`` (H, W, 3) uint8,
    fields x y z rgb (packed), 16 bytes a point, little-endian."""
    ts = typestore
    point_field, header = ts.types["sensor_msgs/msg/PointField"], ts.types["std_msgs/msg/Header"]
    time_, cloud = ts.types["builtin_interfaces/msg/Time"], ts.types["sensor_msgs/msg/PointCloud2"]
    h, w = points.shape[:2]
    packed = np.zeros((h, w), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                     ("rgb", "<u4")])
    packed["x"], packed["y"], packed["z"] = points[..., 0], points[..., 1], points[..., 2]
    c = rgb.astype(np.uint32)
    packed["rgb"] = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
    fields = [point_field(name=n, offset=4 * i, datatype=7 if n != "rgb" else 6, count=1)
              for i, n in enumerate(("x", "y", "z", "rgb"))]
    header_kw: dict[str, Any] = {
        "stamp": time_(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), "frame_id": "camera"}
    if ros1:
        header_kw["seq"] = 0
    return cloud(header=header(**header_kw), height=h, width=w, fields=fields,
                 is_bigendian=False, point_step=16, row_step=16 * w,
                 data=np.frombuffer(packed.tobytes(), np.uint8), is_dense=False)


def write_cloud_bag(path: str | Path, clouds: Sequence[tuple[np.ndarray, np.ndarray]],
                    store: Literal["ros1", "ros2"] = "ros1", topic: str = TOPIC) -> Path:
    """Write ``clouds`` (points, rgb) at 30 Hz from ``FIRST_STAMP_NS`` on ``topic``: a
    ``.bag`` file (``ros1``) or a ROS 2 bag folder (``ros2``)."""
    from rosbags.typesys import Stores, get_typestore
    path = Path(path)
    ros1 = store == "ros1"
    if ros1:
        from rosbags.rosbag1 import Writer
        ts = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer
        ts = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(path, version=8)
    with writer:
        conn = writer.add_connection(topic, "sensor_msgs/msg/PointCloud2", typestore=ts)
        for i, (points, rgb) in enumerate(clouds):
            stamp = FIRST_STAMP_NS + i * PERIOD_NS
            msg = cloud_message(ts, points, rgb, stamp, ros1)
            data = (ts.serialize_ros1(msg, conn.msgtype) if ros1
                    else ts.serialize_cdr(msg, conn.msgtype))
            writer.write(conn, stamp, data)
    return path
