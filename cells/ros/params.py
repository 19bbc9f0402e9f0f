"""The ``ros2`` params every ROS 2 cell shares: the node it belongs to and its Zenoh
session. Cells with equal ``ros2`` params share one node."""

from __future__ import annotations

import os
from typing import Literal

import pydantic
from pydantic import Field

from cells.ros.node import DEFAULT_CONNECT, DEFAULT_LISTEN, NodeSettings
from cells.ros.wire import WireError, check_topic
from graphkit import Params


class NodeParams(Params):
    node: str = Field("graphkit", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$",
                      description="ROS 2 node name.")
    namespace: str = Field("/", description="Node namespace; relative topics go under it.")
    domain: int | None = Field(None, ge=0, le=232, description="ROS domain id (default: "
                               "$ROS_DOMAIN_ID, else 0).")
    connect: list[str] = Field(list(DEFAULT_CONNECT), description="Zenoh endpoints to "
                               "connect to (rmw_zenoh's router by default).")
    listen: list[str] = Field(list(DEFAULT_LISTEN), description="Zenoh endpoints to "
                              "listen on (peers connect here).")
    zenoh_config: str | None = Field(None, description="A Zenoh JSON5 config file, "
                                     "instead of connect/listen.")
    remap: dict[str, str] = Field(default_factory=dict, description="Topic remapping, "
                                  "from → to, like ROS's --remap.")
    wire: Literal["rmw_zenoh", "bridge"] = Field(
        "rmw_zenoh", description="rmw_zenoh's keys and attachments (a ROS 2 system with "
        "RMW_IMPLEMENTATION=rmw_zenoh_cpp), or zenoh-bridge-ros2dds's (a DDS-based system "
        "behind the bridge: keys are topic names, types unchecked).")

    @pydantic.field_validator("namespace")
    @classmethod
    def _namespace(cls, v: str) -> str:
        if v.strip("/"):
            try:
                check_topic("/" + v.strip("/"))
            except WireError:
                raise ValueError(f"'{v}' is not a valid ROS 2 namespace") from None
        return "/" + v.strip("/")

    @pydantic.field_validator("remap")
    @classmethod
    def _remap(cls, v: dict[str, str]) -> dict[str, str]:
        for target in v.values():
            if target.startswith("/"):
                try:
                    check_topic(target)
                except WireError as err:
                    raise ValueError(str(err)) from None
        return v

    def settings(self) -> NodeSettings:
        domain = self.domain
        if domain is None:
            env = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            if not env.isdigit():
                raise WireError(f"ROS_DOMAIN_ID='{env}' is not a domain number")
            domain = int(env)
        return NodeSettings(self.node, self.namespace, domain, tuple(self.connect),
                            tuple(self.listen), self.zenoh_config, self.wire)
