"""KinectSource's ros2 backend against a camera node in the same process: clouds, depth
images with CameraInfo, colour and tf, drop-oldest when the graph falls behind, and bad
input skipped with one warning per kind and a count."""

import time

import numpy as np
import pytest

from cells.io.pcd import read_pcd
from cells.ros import messages, wire
from cells.ros.node import Publisher, acquire, release
from cells.ros.player import CameraPlayer
from cells.sim.kinect_model import KinectNoise
from cells.sources.kinect import KinectSource
from graphkit import EndOfStream, RunContext


@pytest.fixture
def mosd_cloud(data_dir):
    return read_pcd(data_dir / "mosd" / "learn0.pcd")


def _source(ros2_params, tmp_path=None, **params):
    params.setdefault("timeout", 3.0)
    src = KinectSource(backend="ros2", ros2=ros2_params, **params)
    src.context = RunContext(tmp_path or ".", "test")
    src.node_id = "kinect"
    src.start()
    return src


def _camera(camera_settings, **kw):
    return CameraPlayer(camera_settings, block=True, **kw)


def _deliver(cam, src, cloud, frame=None, period=0.5):
    """Publish until the source has a frame (right after the subscription matches, Zenoh
    may not route the very first sample yet); returns the source's outputs."""
    return _until_received(lambda: cam.publish(cloud, frame), src, period)


def _until_received(publish, src, period=0.5):
    import threading
    got = threading.Event()

    def repeat():
        while not got.is_set():
            publish()
            got.wait(period)
    sender = threading.Thread(target=repeat)
    sender.start()
    try:
        return src.process()
    finally:
        got.set()
        sender.join()


def test_organized_cloud_arrives_as_sent(camera_settings, ros2_params, mosd_cloud):
    src = _source(ros2_params)
    cam = _camera(camera_settings)
    try:
        assert cam.pubs["cloud"].wait_for_subscribers()
        before = time.time_ns()
        out = _deliver(cam, src, mosd_cloud)
    finally:
        cam.close()
        src.stop()
    got = out["cloud"]
    assert got.points.shape == mosd_cloud.points.shape
    np.testing.assert_array_equal(got.points, mosd_cloud.points)  # NaN where NaN
    np.testing.assert_array_equal(got.colors, mosd_cloud.colors)
    assert before <= out["frame"].stamp_ns <= time.time_ns()
    assert out["frame"].intrinsics.fx == pytest.approx(525.0, abs=0.01)


def test_unorganized_cloud_gives_no_frame(camera_settings, ros2_params, mosd_cloud, rng):
    pts = mosd_cloud.points.reshape(-1, 3)
    keep = np.isfinite(pts).all(axis=1)
    order = rng.permutation(int(keep.sum()))
    from cells.types import PointCloud
    flat = PointCloud(pts[keep][order], mosd_cloud.colors.reshape(-1, 3)[keep][order])
    src = _source(ros2_params)
    cam = _camera(camera_settings)
    try:
        assert cam.pubs["cloud"].wait_for_subscribers()
        out = _deliver(cam, src, flat)
    finally:
        cam.close()
        src.stop()
    assert out["frame"] is None and not out["cloud"].organized
    np.testing.assert_array_equal(out["cloud"].points, flat.points)


def test_depth_image_with_camera_info_colour_and_tf(camera_settings, ros2_params):
    """A simulated office tour as depth + CameraInfo + colour, its poses on /tf: the
    frames come back with the simulator's depth, colour, intrinsics and pose."""
    sim = KinectSource(family="office_tour", scenes=1, frames_per_scene=3,
                       noise=KinectNoise(), truth=False, width=320, height=240)
    sim.start()
    src = _source(ros2_params, info_topic="/camera/depth/camera_info",
                  topic="/camera/depth/image_raw", color_topic="/camera/rgb/image_raw",
                  world_frame="map", queue=3)
    cam = _camera(camera_settings, mode="depth", world_frame="map")
    try:
        assert cam.pubs["depth"].wait_for_subscribers()
        time.sleep(0.3)  # the info, colour and tf subscriptions match too
        first = sim.process()
        sent = [first["frame"]]
        got = [_deliver(cam, src, first["cloud"], first["frame"])["frame"]]
        for _ in range(2):
            out = sim.process()
            cam.publish(out["cloud"], out["frame"])
            sent.append(out["frame"])
            time.sleep(0.05)
        got += [src.process()["frame"] for _ in range(2)]
    finally:
        cam.close()
        src.stop()
        sim.stop()
    for a, b in zip(sent, got, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.color, b.color)
        assert (a.intrinsics.fx, a.intrinsics.cx) == (b.intrinsics.fx, b.intrinsics.cx)
        np.testing.assert_allclose(b.pose, a.pose, atol=1e-9)


def test_the_oldest_frames_are_dropped_when_the_graph_falls_behind(
        camera_settings, ros2_params, mosd_cloud):
    src = _source(ros2_params, queue=2)
    cam = _camera(camera_settings)
    try:
        assert cam.pubs["cloud"].wait_for_subscribers()
        _deliver(cam, src, mosd_cloud, period=1.0)  # the route is up
        time.sleep(0.3)
        received, dropped, lost = src._backend.counts()
        stamps = [cam.publish(mosd_cloud, stamp_ns=10**18 + i) for i in range(8)]
        time.sleep(0.5)
        got = [src.process()["frame"].timestamp for _ in range(2)]
        assert src._backend.counts() == (received + 8, dropped + 6, lost)
    finally:
        cam.close()
        src.stop()
    assert got == pytest.approx([stamps[-2] * 1e-9, stamps[-1] * 1e-9])


def test_the_stream_ends_after_the_timeout(ros2_params):
    src = _source(ros2_params, timeout=0.2)
    try:
        with pytest.raises(EndOfStream):
            src.process()
    finally:
        src.stop()


def _bad_inputs(node, src, mosd_cloud):
    """Publish one of each bad kind on /camera/depth/points."""
    topic = "/camera/depth/points"
    good = Publisher(node, topic, messages.CLOUD, wire.SENSOR_QOS, block=True)
    assert good.wait_for_subscribers()
    _until_received(lambda: good.publish(messages.cloud_message(mosd_cloud, 1, "cam")), src)
    time.sleep(0.6)  # a second warm-up copy, if one was sent, has arrived: drop it
    src._backend._main.buffer.items.clear()
    good.publish_cdr(b"\x00\x01\x00\x00garbage")  # malformed CDR
    lying = messages.cloud_message(mosd_cloud, 1, "cam")
    lying.row_step *= 2  # claims twice the bytes it holds
    good.publish(lying)
    fields = messages.cloud_message(mosd_cloud, 1, "cam")
    fields.fields[2].offset = fields.point_step  # z beyond the point
    good.publish(fields)
    key = wire.topic_key(0, topic, messages.CLOUD, "RIHS01_" + "0" * 64)
    node.session.put(key, messages.serialize(fields, messages.CLOUD),
                     attachment=wire.Attachment(1, 1, good.gid).encode())  # hash mismatch
    node.session.put(good.key, b"\x00\x01\x00\x00")  # no attachment
    good.publish(messages.cloud_message(mosd_cloud, 7, "cam"), 7)  # finally a good one
    return good


def test_bad_input_is_skipped_with_one_warning_per_kind(camera_settings, ros2_params,
                                                        mosd_cloud, tmp_path):
    src = _source(ros2_params, tmp_path, queue=10)
    node = acquire(camera_settings)
    try:
        pub = _bad_inputs(node, src, mosd_cloud)
        time.sleep(0.3)
        out = src.process()  # the good frame, past the bad ones
        pub.close()
    finally:
        release(node)
        src.stop()
    assert out["frame"].timestamp == pytest.approx(7e-9)
    lines = src.context.warning_lines()
    text = "\n".join(lines)
    assert "malformed CDR" in text
    assert "PointCloud2 inconsistent" in text and "needs" in text
    assert "type hash mismatch" in text
    assert "without an rmw_zenoh attachment" in text
    assert len(lines) == 4  # the two lying clouds are one kind, counted twice
    assert any("2 frames" in line and "PointCloud2 inconsistent" in line for line in lines)


def test_a_missing_transform_skips_the_frame(camera_settings, ros2_params, mosd_cloud,
                                             tmp_path):
    src = _source(ros2_params, tmp_path, world_frame="map", timeout=0.5)
    cam = _camera(camera_settings)
    try:
        assert cam.pubs["cloud"].wait_for_subscribers()
        for _ in range(3):  # the first may come before Zenoh routes it
            cam.publish(mosd_cloud)
            time.sleep(0.2)
        with pytest.raises(EndOfStream):  # skipped, then nothing more came
            src.process()
    finally:
        cam.close()
        src.stop()
    text = "\n".join(src.context.warning_lines())
    assert "no transform from 'camera_depth_optical_frame' to 'map'" in text


def test_bad_params_are_refused_before_anything_runs():
    import pydantic
    with pytest.raises(pydantic.ValidationError, match="not a valid ROS 2 namespace"):
        KinectSource(backend="ros2", ros2={"namespace": "/3d"})
    with pytest.raises(pydantic.ValidationError, match="not a valid ROS 2 topic name"):
        KinectSource(backend="ros2", topic="camera//points")
    with pytest.raises(pydantic.ValidationError, match="does not apply to backend"):
        KinectSource(backend="pcd", path="x.pcd", world_frame="map")
