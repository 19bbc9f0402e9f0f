"""Sinks that publish results on ROS 2 topics over Zenoh (``rmw_zenoh``'s wire format),
for RViz, Foxglove and the rest of a robot: labelled clouds (``PointCloud2`` with a
``label`` field), detections (``vision_msgs/Detection3DArray``), markers of objects,
furniture and repaired meshes (``visualization_msgs/MarkerArray``) and the OctoMap
(``octomap_msgs/Octomap``, in ``cells.mapping.publish``).

Results are reliable, keep-last 10. Each message carries the stamp of the frame it was
computed from (``frame``), so a subscriber can match it to the sensor data.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np
from pydantic import Field, field_validator

from cells.ros import messages, results, wire
from cells.ros.node import Publisher, acquire, release
from cells.ros.params import NodeParams
from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Params


class PublisherParams(Params):
    topic: str = Field(description="Topic to publish on (relative: under the namespace; "
                       "'~/x': under the node).")
    frame_id: str = Field("camera_depth_optical_frame", description="tf frame of the "
                          "results (the camera's optical frame).")
    ros2: NodeParams = Field(default_factory=NodeParams, description="The ROS 2 node and "
                             "its Zenoh session.")

    _topic = field_validator("topic")(classmethod(lambda cls, v: wire.check_name(v)))


class Ros2Publisher(Cell):
    """Base of the publishing sinks: one publisher on one topic of a shared node."""

    abstract = True
    msgtype: ClassVar[str] = ""
    default_topic: ClassVar[str] = ""

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._node: Any = None
        self._pub: Publisher | None = None

    def start(self) -> None:
        node = self._node = acquire(self.params.ros2.settings())
        try:
            topic = node.topic(self.params.topic, dict(self.params.ros2.remap))
            self._pub = Publisher(node, topic, self.msgtype, wire.RESULT_QOS)
        except Exception:
            self.stop()
            raise

    @property
    def publisher(self) -> Publisher:
        return self._pub

    @staticmethod
    def stamp_ns(frame: RGBDFrame | None) -> int:
        """The frame's stamp in ns: its sensor message's exactly, else from its
        timestamp; now when there is no frame or it has no stamp."""
        if frame is not None and frame.stamp_ns is not None:
            return frame.stamp_ns
        if frame is not None and frame.timestamp > 0:
            return round(frame.timestamp * 1e9)
        return time.time_ns()

    def stop(self) -> None:
        if self._pub is not None:
            self._pub.close()
            self._pub = None
        if self._node is not None:
            release(self._node)
            self._node = None


def publisher_params(default_topic: str) -> type[PublisherParams]:
    """Publisher params whose ``topic`` defaults to ``default_topic``."""
    class P(PublisherParams):
        topic: str = Field(default_topic, description="Topic to publish on (relative: "
                           "under the namespace; '~/x': under the node).")
    P.__name__ = P.__qualname__ = "Params"
    return P


class PublishCloud(Ros2Publisher):
    """Publish a cloud as a ``sensor_msgs/PointCloud2``: x y z, rgb, and a ``label``
    field when labels are given (organized as the input: height H, or 1)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3) or (N, 3), metres"),
              Input("labels", np.ndarray, "uint32 labels of the cloud's leading shape",
                    default=None),
              Input("frame", RGBDFrame | None, "the frame the cloud came from (its stamp)",
                    default=None))
    Params = publisher_params("~/labels")
    msgtype = messages.CLOUD

    def process(self, cloud: PointCloud, labels: np.ndarray | None,
                frame: RGBDFrame | None) -> None:
        self.publisher.publish(messages.cloud_message(
            cloud, self.stamp_ns(frame), self.params.frame_id, labels))


class PublishDetections(Ros2Publisher):
    """Publish a ``vision_msgs/Detection3DArray``: one detection per table-top object
    (its box; the recognized model and score when detections are connected), or per
    detection (bin picking: the model, its 6D pose, its score)."""

    inputs = (Input("objects", list, "ObjectDescription per object", default=None),
              Input("detections", list, "Detection per object (same order), or alone",
                    default=None),
              Input("frame", RGBDFrame | None, "the frame they came from (its stamp)",
                    default=None))
    Params = publisher_params("~/detections")
    msgtype = messages.DETECTIONS

    def process(self, objects: list | None, detections: list | None,
                frame: RGBDFrame | None) -> None:
        self.publisher.publish(results.detections_message(
            self.stamp_ns(frame), self.params.frame_id, objects, detections))


class MarkerParams(publisher_params("~/markers")):
    world_frame: str = Field("map", description="tf frame of furniture boxes (they are "
                             "in the world frame).")


class PublishMarkers(Ros2Publisher):
    """Publish a ``visualization_msgs/MarkerArray`` for RViz and Foxglove: a box and a
    label per object and per piece of furniture, a triangle list per repaired mesh; the
    previous frame's markers are deleted first."""

    inputs = (Input("objects", list, "ObjectDescription per object", default=None),
              Input("detections", list, "Detection per object (names the boxes)",
                    default=None),
              Input("furniture", list, "FurnitureObject per piece (world frame)",
                    default=None),
              Input("meshes", list, "ObjectMesh per object (camera frame)", default=None),
              Input("frame", RGBDFrame | None, "the frame they came from (its stamp)",
                    default=None))
    Params = MarkerParams
    msgtype = messages.MARKERS

    def process(self, objects: list | None, detections: list | None,
                furniture: list | None, meshes: list | None,
                frame: RGBDFrame | None) -> None:
        self.publisher.publish(results.markers_message(
            self.stamp_ns(frame), self.params.frame_id, objects, detections, furniture,
            meshes, self.params.world_frame))
