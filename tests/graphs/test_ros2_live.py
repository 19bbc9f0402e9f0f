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


def _run(path, overrides, collect, tmp, live=False, frames=None):
    graph = load_graph(path, overrides=overrides)
    context = RunContext(tmp, graph.name)
    context.live = live
    result = SequentialScheduler().run(graph, frames=frames, collect=collect,
                                       context=context)
    assert result.failures == [], result.failures
    return result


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
    cam = CameraPlayer(camera_settings)
    robot = acquire(camera_settings)
    labels_sub = Subscription(robot, "/graphkit/labels", messages.CLOUD, wire.RESULT_QOS,
                              10)
    dets_sub = Subscription(robot, "/graphkit/detections", messages.DETECTIONS,
                            wire.RESULT_QOS, 10)
    overrides = _connect(["tabletop/kinect", "labels", "detections", "markers"],
                         ros2_params) + ["tabletop/kinect.timeout=5"]
    box: dict = {}
    run = threading.Thread(target=lambda: box.update(result=_run(
        REPO / "graphs/ros2_tabletop.yaml", overrides, [], tmp_path / "live", live=True,
        frames=len(files))))
    run.start()
    got_labels, got_dets = [], []
    try:
        assert cam.pubs["cloud"].wait_for_subscribers(10)
        for f in files:  # one at a time: the next only after the results came
            stamp = cam.publish(read_pcd(f))
            for sub, out in ((labels_sub, got_labels), (dets_sub, got_dets)):
                item = sub.buffer.get(30)
                assert item is not None, f"no result for {f}"
                msg = messages.deserialize(item.payload, sub.msgtype)
                assert messages.stamp_of(msg) == stamp  # stamped as the cloud it came from
                out.append(msg)
        run.join(60)
    finally:
        labels_sub.close()
        dets_sub.close()
        release(robot)
        cam.close()
    assert not run.is_alive()
    live = box["result"]
    assert live.iterations == len(files) and live.stats.live.dropped == 0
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


def test_office_objects_live_with_poses_from_tf(tmp_path, camera_settings, ros2_params):
    n = 2
    sim_params = ["kinect.scenes=2", "kinect.seed=3", "write_objects.every=0"]
    offline = _run(REPO / "graphs/office_objects.yaml", sim_params, ["recognize.objects"],
                   tmp_path / "offline")
    sim = KinectSource(family="office", scenes=n, seed=3, truth=False)
    sim.start()
    cam = CameraPlayer(camera_settings, world_frame="map")
    overrides = _connect(["kinect"], ros2_params) + [
        "kinect.backend=ros2", "kinect.world_frame=map", "kinect.timeout=5",
        "kinect.queue=4", "write_objects.every=0"]
    box: dict = {}
    run = threading.Thread(target=lambda: box.update(result=_run(
        REPO / "graphs/office_objects.yaml", overrides, ["recognize.objects"],
        tmp_path / "live", live=True, frames=n)))
    run.start()
    try:
        assert cam.pubs["cloud"].wait_for_subscribers(10)
        time.sleep(0.3)  # the /tf subscription matches too
        for _ in range(n):
            out = sim.process()
            cam.publish(out["cloud"], out["frame"])
        run.join(60)
    finally:
        cam.close()
        sim.stop()
    assert not run.is_alive()
    live = box["result"].collected["recognize.objects"]
    for a_list, b_list in zip(offline.collected["recognize.objects"], live, strict=True):
        assert [o.cls for o in a_list] == [o.cls for o in b_list]
        for a, b in zip(a_list, b_list, strict=True):
            np.testing.assert_allclose(b.center, a.center, atol=1e-4)
            np.testing.assert_allclose(b.size, a.size, atol=1e-4)
    assert sum(len(x) for x in live) > 0  # furniture found: a real comparison
