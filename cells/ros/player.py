"""Publish frames as a ROS 2 Kinect driver would: a ``PointCloud2``, or a depth ``Image``
with its ``CameraInfo`` and a colour ``Image``, and the camera pose on ``/tf`` — for
trying a live graph without a robot (``graphkit ros2 play``), for tests and benchmarks."""

from __future__ import annotations

import time
from typing import Any, Literal

from cells.ros import messages, wire
from cells.ros.node import NodeSettings, Publisher, acquire, release
from cells.types import PointCloud, RGBDFrame

CLOUD_TOPIC = "/camera/depth/points"
DEPTH_TOPIC = "/camera/depth/image_raw"
INFO_TOPIC = "/camera/depth/camera_info"
COLOR_TOPIC = "/camera/rgb/image_raw"
CAMERA_FRAME = "camera_depth_optical_frame"


class CameraPlayer:
    """A simulated camera node publishing one frame per :meth:`publish` call: sensor
    data best effort, as a driver sends it; ``block`` makes Zenoh wait rather than drop
    when busy (tests that must see every frame)."""

    def __init__(self, settings: NodeSettings, mode: Literal["cloud", "depth"] = "cloud",
                 world_frame: str | None = None, camera_frame: str = CAMERA_FRAME,
                 cloud_topic: str = CLOUD_TOPIC, depth_topic: str = DEPTH_TOPIC,
                 info_topic: str = INFO_TOPIC, color_topic: str = COLOR_TOPIC,
                 block: bool = False):
        self.node = acquire(settings)
        self.mode, self.world_frame, self.camera_frame = mode, world_frame, camera_frame
        q = wire.SENSOR_QOS
        self.pubs: dict[str, Publisher] = {}
        if mode == "cloud":
            self.pubs["cloud"] = Publisher(self.node, cloud_topic, messages.CLOUD, q, block)
        else:
            self.pubs["depth"] = Publisher(self.node, depth_topic, messages.IMAGE, q, block)
            self.pubs["info"] = Publisher(self.node, info_topic, messages.INFO, q, block)
            self.pubs["color"] = Publisher(self.node, color_topic, messages.IMAGE, q, block)
        if world_frame is not None:
            self.pubs["tf"] = Publisher(self.node, "/tf", messages.TF, wire.Qos(depth=100))

    def publish(self, cloud: PointCloud, frame: RGBDFrame | None = None,
                stamp_ns: int | None = None) -> int:
        """Publish one frame (its pose on /tf first, when known); returns its header stamp.
        The attachments carry the time of sending, as rmw_zenoh's do."""
        stamp = time.time_ns() if stamp_ns is None else stamp_ns
        cam = self.camera_frame
        if "tf" in self.pubs and frame is not None and frame.pose is not None:
            self.pubs["tf"].publish(messages.tf_message([messages.transform_message(
                frame.pose, stamp, self.world_frame, cam)]))
        if self.mode == "cloud":
            self.pubs["cloud"].publish(messages.cloud_message(cloud, stamp, cam))
            return stamp
        if frame is None:
            raise ValueError("depth mode publishes RGB-D frames; this one is a bare cloud")
        self.pubs["info"].publish(messages.camera_info_message(frame.intrinsics, stamp, cam))
        if frame.color is not None:
            self.pubs["color"].publish(messages.color_message(frame.color, stamp, cam))
        self.pubs["depth"].publish(messages.depth_message(frame.depth, stamp, cam))
        return stamp

    def close(self) -> None:
        for pub in self.pubs.values():
            pub.close()
        release(self.node)


def play(source: Any, player: CameraPlayer, rate: float, frames: int | None = None,
         on_frame: Any = None) -> int:
    """Publish a started KinectSource's frames at ``rate`` Hz; returns how many."""
    from graphkit import EndOfStream
    period, n = 1.0 / rate, 0
    t0 = time.monotonic()
    while frames is None or n < frames:
        try:
            out = source.process()
        except EndOfStream:
            break
        due = t0 + n * period
        if due > time.monotonic():
            time.sleep(due - time.monotonic())
        player.publish(out["cloud"], out["frame"])
        n += 1
        if on_frame is not None:
            on_frame(n)
    return n
