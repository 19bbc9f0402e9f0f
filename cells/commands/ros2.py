"""``graphkit ros2 play|topics|echo``: a simulated Kinect on ROS 2 topics, the ROS 2 graph
as ``rmw_zenoh`` announces it, and a topic's messages decoded — for running and
debugging live graphs without a ROS install (a plugin command of the graphkit CLI)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from graphkit.errors import UsageError


def _zenoh_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (default tcp/localhost:7447, "
                   "rmw_zenoh's router); repeatable")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (default tcp/localhost:0)")
    p.add_argument("--domain", type=int, default=None, help="ROS domain id "
                   "(default $ROS_DOMAIN_ID or 0)")


def register(sub: Any) -> None:
    ros2 = sub.add_parser("ros2", help="ROS 2 over Zenoh: play a simulated or recorded "
                          "Kinect, list topics, echo messages")
    cmds = ros2.add_subparsers(dest="ros2_command", parser_class=type(ros2))
    play = cmds.add_parser("play", help="publish a KinectSource's frames as a ROS 2 "
                           "Kinect driver would")
    play.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V",
                      help="a KinectSource param (backend=pcd, path=…, family=…)")
    play.add_argument("--rate", type=float, default=30.0, help="frames per second")
    play.add_argument("--frames", type=int, default=None, help="stop after N frames")
    play.add_argument("--mode", choices=("cloud", "depth"), default="cloud",
                      help="PointCloud2, or depth Image + CameraInfo + colour Image")
    play.add_argument("--world-frame", default=None, metavar="FRAME",
                      help="also publish the camera pose in FRAME on /tf")
    topics = cmds.add_parser("topics", help="nodes and topics announced by liveliness "
                             "tokens (like ros2 node list / ros2 topic list -t)")
    topics.add_argument("--wait", type=float, default=1.0, help="seconds to listen")
    echo = cmds.add_parser("echo", help="print a topic's messages, decoded")
    echo.add_argument("topic")
    echo.add_argument("type", help="message type, e.g. vision_msgs/msg/Detection3DArray")
    echo.add_argument("--count", type=int, default=1, help="messages to print")
    echo.add_argument("--timeout", type=float, default=10.0, help="seconds to wait")
    for p in (play, topics, echo):
        _zenoh_options(p)
    ros2.set_defaults(handler=run)


def _settings(opts: argparse.Namespace, node: str) -> Any:
    from cells.ros.params import NodeParams
    values: dict[str, Any] = {"node": node}
    if opts.connect is not None:
        values["connect"] = opts.connect
    if opts.listen is not None:
        values["listen"] = opts.listen
    if opts.domain is not None:
        values["domain"] = opts.domain
    try:
        return NodeParams(**values).settings()
    except Exception as err:
        raise UsageError(str(err)) from err


def run(opts: argparse.Namespace) -> int:
    if not opts.ros2_command:
        raise UsageError("say what to do: graphkit ros2 play|topics|echo")
    return {"play": _play, "topics": _topics, "echo": _echo}[opts.ros2_command](opts)


def _play(opts: argparse.Namespace) -> int:
    import pydantic

    from cells.ros.player import CameraPlayer, play
    from cells.sources.kinect import KinectSource
    from graphkit.yamlsource import parse_scalar
    if opts.rate <= 0:
        raise UsageError(f"--rate must be > 0; got {opts.rate}")
    params: dict[str, Any] = {}
    for text in opts.sets:
        key, eq, raw = text.partition("=")
        if not eq or not key.strip():
            raise UsageError(f"--set '{text}' must look like key=value")
        params[key.strip()] = parse_scalar(raw)
    try:
        source = KinectSource(params)
    except pydantic.ValidationError as err:
        raise UsageError(f"KinectSource params: {err}") from err
    source.start()
    player = CameraPlayer(_settings(opts, "kinect"), opts.mode, opts.world_frame)
    try:
        n = play(source, player, opts.rate, opts.frames)
    except KeyboardInterrupt:
        n = -1
    finally:
        player.close()
        source.stop()
    print(f"published {n if n >= 0 else 'frames until Ctrl-C'}", file=sys.stderr)
    return 0


def _topics(opts: argparse.Namespace) -> int:
    from cells.ros import wire
    from cells.ros.node import acquire, release
    node = acquire(_settings(opts, "graphkit_topics"))
    try:
        time.sleep(opts.wait)
        replies = node.session.liveliness().get(f"{wire.ADMIN_SPACE}/{node.settings.domain}/**")
        tokens = []
        for reply in replies:
            if reply.ok is not None:
                try:
                    tokens.append(wire.parse_token(str(reply.ok.key_expr)))
                except wire.WireError:
                    continue
    finally:
        release(node)
    nodes = sorted({(t.namespace.rstrip("/") + "/" + t.node) for t in tokens
                    if t.kind == "NN"})
    topics: dict[str, set[str]] = {}
    for t in tokens:
        if t.kind in ("MP", "MS"):
            topics.setdefault(t.topic, set()).add(f"{t.msgtype} ({t.kind})")
    print("nodes:")
    for n in nodes:
        print(f"  {n}")
    print("topics:")
    for name in sorted(topics):
        print(f"  {name} [{', '.join(sorted(topics[name]))}]")
    return 0


def _echo(opts: argparse.Namespace) -> int:
    from cells.errors import DataError
    from cells.ros import messages, wire
    from cells.ros.node import Subscription, acquire, release
    try:
        messages.type_hash(opts.type)
    except Exception as err:
        raise UsageError(f"unknown message type '{opts.type}' ({err})") from err
    node = acquire(_settings(opts, "graphkit_echo"))
    try:
        topic = node.topic(opts.topic)
        sub = Subscription(node, topic, opts.type, wire.RESULT_QOS, 10)
        shown, deadline = 0, time.monotonic() + opts.timeout
        while shown < opts.count and time.monotonic() < deadline:
            item = sub.buffer.get(0.1)
            if item is None:
                continue
            try:
                msg = messages.deserialize(item.payload, opts.type)
            except DataError as err:
                print(f"skipped: {err}", file=sys.stderr)
                continue
            print(json.dumps({"sequence": item.attachment.sequence,
                              "stamp_ns": item.attachment.stamp_ns,
                              "message": _plain(msg)}))
            shown += 1
        sub.close()
    finally:
        release(node)
    if shown < opts.count:
        print(f"graphkit: {shown} of {opts.count} message(s) on {opts.topic} within "
              f"{opts.timeout} s", file=sys.stderr)
        return 1
    return 0


def _plain(value: Any, depth: int = 0) -> Any:
    """A JSON-able summary: long arrays as their length and dtype."""
    import numpy as np
    if isinstance(value, np.ndarray):
        return value.tolist() if value.size <= 16 else f"<{value.size} × {value.dtype}>"
    if isinstance(value, list):
        return [_plain(v, depth + 1) for v in value[:8]] + (
            [f"… {len(value) - 8} more"] if len(value) > 8 else [])
    if hasattr(value, "__dataclass_fields__"):
        return {k: _plain(getattr(value, k), depth + 1) for k in value.__dataclass_fields__
                if k != "__msgtype__"}
    return value
