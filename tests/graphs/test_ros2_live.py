"""The shipped graphs live on ROS 2 topics, against their offline runs on the same frames:
real mOSD clouds published as PointCloud2 through graphs/ros2_tabletop.yaml (its published
labels and detections, decoded with rosbags, equal tabletop.yaml's on the PCD files), and
a simulated office sequence as PointCloud2 with its camera poses on /tf through
office_objects.yaml (the furniture equals the simulator-fed run's)."""

import threading
import time

import numpy as np
import pytest

from cells.io.pcd import read_pcd
from cells.ros import messages, wire
from cells.ros.node import Subscription, acquire, release
from cells.ros.player import CameraPlayer
from cells.sources.kinect import KinectSource
from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler
from tests.conftest import REPO

MOSD = ["learn0.pcd", "learn6.pcd", "learn25.pcd"]


def _run(path, overrides, collect, tmp, live=False, frames=None, context=None):
    graph = load_graph(path, overrides=overrides)
    context = context or RunContext(tmp, graph.name)
    context.live = live
    result = SequentialScheduler().run(graph, frames=frames, collect=collect,
                                       context=context)
    assert result.failures == [], result.failures
    return result


def _stop(context, run):
    """Ask the live run to stop, as Ctrl-C does, and wait for it."""
    context.request_stop()
    run.join(60)


def _exchange(send, subs, waits=(15, 10, 10)):
    """Send a frame (``send()`` returns its stamp) and collect each subscription's message
    of that stamp. Right after matching, Zenoh may not route the very first sample, so a
    frame without results is sent again (a new stamp); results of other stamps are
    skipped. Returns {subscription: message}."""
    for wait in waits:
        stamp = send()
        got = {}
        deadline = time.monotonic() + wait
        while len(got) < len(subs) and time.monotonic() < deadline:
            for sub in subs:
                if sub in got:
                    continue
                item = sub.buffer.get(0.05)
                if item is None:
                    continue
                msg = messages.deserialize(item.payload, sub.msgtype)
                head = msg.markers[0] if sub.msgtype == messages.MARKERS else msg
                if messages.stamp_of(head) == stamp:  # stamped as the cloud it came from
                    got[sub] = msg
        if len(got) == len(subs):
            return got
    raise AssertionError("no results for the frame")


def _connect(cells, ros2_params):
    import json
    value = json.dumps(ros2_params["connect"])
    return [f"{c}.ros2.connect={value}" for c in cells] + [
        f"{c}.ros2.listen=[]" for c in cells]


def test_ros2_tabletop_publishes_what_the_offline_run_computes(
        tmp_path, camera_settings, ros2_params):
    files = [str(REPO / "tests/data/mosd" / f) for f in MOSD]
    offline = _run(REPO / "graphs/tabletop.yaml",
                   ["kinect.backend=pcd", f"kinect.path={files}"],
                   ["restore.labels", "describe.objects", "recognize.detections"],
                   tmp_path / "offline")
    # the robot side: a camera node and a node listening to graphkit's results
    cam = CameraPlayer(camera_settings, block=True)
    robot = acquire(camera_settings)
    labels_sub = Subscription(robot, "/graphkit/labels", messages.CLOUD, wire.RESULT_QOS,
                              10)
    dets_sub = Subscription(robot, "/graphkit/detections", messages.DETECTIONS,
                            wire.RESULT_QOS, 10)
    overrides = _connect(["tabletop/kinect", "labels", "detections", "markers"],
                         ros2_params)
    box: dict = {}
    context = RunContext(tmp_path / "live", "ros2_tabletop")
    run = threading.Thread(target=lambda: box.update(result=_run(
        REPO / "graphs/ros2_tabletop.yaml", overrides, [], None, live=True,
        context=context)))
    run.start()
    got_labels, got_dets = [], []
    try:
        assert cam.pubs["cloud"].wait_for_subscribers(10)
        time.sleep(0.3)  # the graph's publishers match the robot too
        for f in files:  # one at a time: the next only after the results came
            cloud = read_pcd(f)
            got = _exchange(lambda c=cloud: cam.publish(c), [labels_sub, dets_sub])
            got_labels.append(got[labels_sub])
            got_dets.append(got[dets_sub])
        _stop(context, run)
    finally:
        labels_sub.close()
        dets_sub.close()
        release(robot)
        cam.close()
    assert not run.is_alive()
    live = box["result"]
    # stopped as Ctrl-C stops it (maybe inside the last frame, after its results went)
    assert live.stopped_by == "interrupt" and live.stats.live.received >= len(files)
    for i, msg in enumerate(got_labels):
        expected = offline.collected["restore.labels"][i]
        labels = messages.cloud_from_msg(msg).labels
        np.testing.assert_array_equal(labels, expected)
        assert len(np.unique(expected)) > 2  # plane and objects: a real comparison
    for i, msg in enumerate(got_dets):
        objects = offline.collected["describe.objects"][i]
        dets = offline.collected["recognize.detections"][i]
        assert len(msg.detections) == len(objects) > 0
        for d, obj, det in zip(msg.detections, objects, dets, strict=True):
            hyp = d.results[0]
            assert d.id == str(obj.label)
            assert hyp.hypothesis.class_id == det.model
            assert hyp.hypothesis.score == pytest.approx(det.score)
            size = d.bbox.size
            np.testing.assert_allclose([size.x, size.y, size.z], obj.box_extents)
            c = d.bbox.center.position
            np.testing.assert_allclose([c.x, c.y, c.z], obj.box_center)
            p = hyp.pose.pose.position
            np.testing.assert_allclose([p.x, p.y, p.z], np.asarray(det.pose)[:3, 3])


def _with_markers(graph, tmp_path):
    """office_objects.yaml with its furniture published as markers (in the world frame)."""
    text = graph.read_text().replace("connections:\n", "connections:\n"
                                     "  - recognize.objects -> markers.furniture\n"
                                     "  - kinect.frame -> markers.frame\n", 1)
    text = text.replace("\nconnections:", "\n  markers:\n    cell: PublishMarkers\n"
                        "connections:", 1)
    path = tmp_path / "office_live.yaml"
    path.write_text(text)
    return path


def test_office_objects_live_with_poses_from_tf(tmp_path, camera_settings, ros2_params):
    n = 2
    sim_params = ["kinect.scenes=2", "kinect.seed=3", "write_objects.every=0"]
    offline = _run(REPO / "graphs/office_objects.yaml", sim_params, ["recognize.objects"],
                   tmp_path / "offline")
    sim = KinectSource(family="office", scenes=n, seed=3, truth=False)
    sim.start()
    cam = CameraPlayer(camera_settings, world_frame="map", block=True)
    overrides = _connect(["kinect", "markers"], ros2_params) + [
        "kinect.backend=ros2", "kinect.world_frame=map", "write_objects.every=0"]
    graph = REPO / "graphs/office_objects.yaml"
    robot = acquire(camera_settings)
    markers = Subscription(robot, "/graphkit/markers", messages.MARKERS, wire.RESULT_QOS,
                           10)
    box: dict = {}
    context = RunContext(tmp_path / "live", "office_objects")
    run = threading.Thread(target=lambda: box.update(result=_run(
        _with_markers(graph, tmp_path), overrides, ["recognize.objects", "kinect.frame"],
        None, live=True, context=context)))
    run.start()
    try:
        assert cam.pubs["cloud"].wait_for_subscribers(10)
        time.sleep(0.3)  # the /tf subscription and the robot's match too
        published = []
        for _ in range(n):  # one at a time, each sent again until its markers come
            out = sim.process()
            got = _exchange(lambda o=out: cam.publish(o["cloud"], o["frame"]), [markers])
            published.append(got[markers])
        _stop(context, run)
    finally:
        markers.close()
        release(robot)
        cam.close()
        sim.stop()
    assert not run.is_alive()
    result = box["result"]
    # the frames that made it (a frame sent again is there twice), one per scene
    seen, live = set(), []
    for objs, frame in zip(result.collected["recognize.objects"],
                           result.collected["kinect.frame"], strict=True):
        key = frame.depth.tobytes()
        if key not in seen:
            seen.add(key)
            live.append(objs)
    for a_list, b_list in zip(offline.collected["recognize.objects"], live, strict=True):
        assert [o.cls for o in a_list] == [o.cls for o in b_list]
        for a, b in zip(a_list, b_list, strict=True):
            np.testing.assert_allclose(b.center, a.center, atol=1e-4)
            np.testing.assert_allclose(b.size, a.size, atol=1e-4)
    assert sum(len(x) for x in live) > 0  # furniture found: a real comparison
    for msg, objs in zip(published, offline.collected["recognize.objects"], strict=True):
        boxes = [m for m in msg.markers if m.ns == "furniture"]
        names = [m.text.split()[0] for m in msg.markers if m.ns == "furniture_labels"]
        assert names == [o.cls for o in objs]
        for m, o in zip(boxes, objs, strict=True):
            assert m.header.frame_id == "map"
            p = m.pose.position
            np.testing.assert_allclose([p.x, p.y, p.z], o.center, atol=1e-4)
