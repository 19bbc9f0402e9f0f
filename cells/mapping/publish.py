"""``PublishOctomap``: the live OctoMap on a ROS 2 topic as ``octomap_msgs/Octomap``."""

from __future__ import annotations

from pydantic import Field

from cells.mapping.octomap import OccupancyMap
from cells.ros import messages, results
from cells.sinks.ros2 import Ros2Publisher, publisher_params
from cells.types import RGBDFrame
from graphkit import Input


class OctomapParams(publisher_params("~/octomap")):
    frame_id: str = Field("map", description="tf frame of the map (the world frame).")
    every: int = Field(10, ge=1, description="Publish every Nth frame: a map changes "
                       "slowly and its message grows with it.")


class PublishOctomap(Ros2Publisher):
    """Publish the OctoMap as an ``octomap_msgs/Octomap`` (binary OcTree, as
    ``octomap_server`` does), every ``every`` frames."""

    inputs = (Input("map", OccupancyMap, "the live map"),
              Input("frame", RGBDFrame | None, "the frame just inserted (its stamp)",
                    default=None))
    Params = OctomapParams
    msgtype = messages.OCTOMAP

    @classmethod
    def examples(cls) -> list[tuple[dict, dict]]:
        """A map of three occupied cells (no shipped graph publishes the map yet)."""
        import numpy as np
        occ = OccupancyMap(0.05, 0.7, 0.4, 0.12, 0.97)
        occ.insert(np.array([[1.0, 0.0, 0.5], [1.0, 0.2, 0.5], [1.2, 0.0, 0.6]]),
                   np.zeros(3), 5.0)
        return [({}, {"map": occ, "frame": None})]

    def start(self) -> None:
        super().start()
        self._calls = 0

    def process(self, map: OccupancyMap, frame: RGBDFrame | None) -> None:
        self._calls += 1
        if (self._calls - 1) % self.params.every:
            return
        self.publisher.publish(results.octomap_message(
            map.tree, map.resolution, self.stamp_ns(frame), self.params.frame_id))
