"""``graphkit ros2 play|topics|echo``: a Kinect on ROS 2 topics from a recorded backend,
the ROS 2 graph as liveliness tokens announce it, a topic's messages decoded."""

import json
import threading
import time

from cells.ros import messages, wire
from cells.ros.node import NodeSettings, Subscription, acquire, release
from cells.ros.player import CameraPlayer
from graphkit.cli import main
from tests.conftest import REPO


def test_topics_lists_nodes_and_topics(camera_settings, endpoint, capsys):
    cam = CameraPlayer(camera_settings)
    try:
        assert main(["ros2", "topics", "--wait", "0.5", "--connect", endpoint,
                     "--listen", "tcp/127.0.0.1:0"]) == 0
    finally:
        cam.close()
    out = capsys.readouterr().out
    assert "  /kinect" in out
    assert "  /camera/depth/points [sensor_msgs/msg/PointCloud2 (MP)]" in out


def test_play_publishes_recorded_frames(endpoint, capsys):
    """The player listens; a robot connects and counts the clouds it gets."""
    robot = acquire(NodeSettings("robot", "/", 0, (endpoint,), ()))
    sub = Subscription(robot, "/camera/depth/points", messages.CLOUD, wire.SENSOR_QOS, 20)
    path = str(REPO / "tests/data/mosd/learn0.pcd")
    rc = {}
    play = threading.Thread(target=lambda: rc.update(code=main([
        "ros2", "play", "--set", "backend=pcd", "--set", f"path={path}", "--set",
        "loop=true", "--rate", "10", "--frames", "15", "--listen", endpoint,
        "--connect", "tcp/127.0.0.1:9"])))
    play.start()
    play.join(60)
    try:
        assert rc["code"] == 0
        assert sub.buffer.received >= 5  # the first few may precede the route
        item = sub.buffer.get(1.0)
        cloud = messages.cloud_from_msg(messages.deserialize(item.payload, messages.CLOUD))
        assert cloud.points.shape == (480, 640, 3)
    finally:
        sub.close()
        release(robot)
    assert "published 15" in capsys.readouterr().err


def test_echo_prints_decoded_messages(camera_settings, endpoint, capsys):
    node = acquire(camera_settings)
    from cells.ros.node import Publisher
    pub = Publisher(node, "/chatter", "std_msgs/msg/String", wire.RESULT_QOS)
    stop = threading.Event()

    def talk():
        while not stop.is_set():
            pub.publish(messages.new("std_msgs/msg/String", data="hello"))
            time.sleep(0.1)
    talker = threading.Thread(target=talk)
    talker.start()
    try:
        assert main(["ros2", "echo", "/chatter", "std_msgs/msg/String", "--count", "2",
                     "--timeout", "10", "--connect", endpoint, "--listen",
                     "tcp/127.0.0.1:0"]) == 0
    finally:
        stop.set()
        talker.join()
        pub.close()
        release(node)
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 2 and lines[0]["message"]["data"] == "hello"
    assert lines[1]["sequence"] > lines[0]["sequence"] >= 1


def test_bad_arguments_exit_2(capsys):
    assert main(["ros2", "play", "--set", "backend"]) == 2
    assert main(["ros2", "play", "--set", "backend=nope"]) == 2
    assert main(["ros2", "play", "--rate", "0"]) == 2
    assert main(["ros2", "echo", "/x", "sensor_msgs/msg/Nope"]) == 2
    assert main(["ros2"]) == 2
    err = capsys.readouterr().err
    assert "key=value" in err and "KinectSource params" in err and "--rate" in err
