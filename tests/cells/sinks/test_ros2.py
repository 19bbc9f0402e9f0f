"""The publishing sinks: what a ROS 2 subscriber receives from each, decoded with
rosbags — labelled clouds, detections (table-top objects and bin-picking poses), markers
of objects, furniture and meshes, and the OctoMap."""

from types import SimpleNamespace

import numpy as np
import pytest

from cells.mapping.octomap import OccupancyMap
from cells.mapping.publish import PublishOctomap
from cells.ros import messages, results, wire
from cells.ros.node import Subscription, acquire, release
from cells.sinks.ros2 import PublishCloud, PublishDetections, PublishMarkers
from cells.types import Detection, Intrinsics, Mesh, PointCloud, RGBDFrame

STAMP = 1_700_000_000_123_456_789


def _frame():
    return RGBDFrame(np.ones((2, 3), np.float32), Intrinsics(3, 2, 1, 1, 1, 1),
                     stamp_ns=STAMP)


def _received(cell_cls, robot_settings, ros2_params, msgtype, topic, **inputs):
    """Start the sink, publish once, and return the decoded message a robot got."""
    robot = acquire(robot_settings)
    sub = Subscription(robot, topic, msgtype, wire.RESULT_QOS, 4)
    cell = cell_cls(ros2=ros2_params)
    cell.start()
    try:
        assert cell.publisher.wait_for_subscribers()
        cell.process(**inputs)
        item = sub.buffer.get(5.0)
    finally:
        cell.stop()
        sub.close()
        release(robot)
    assert item is not None
    return messages.deserialize(item.payload, msgtype)


def _obj(label, center):
    return SimpleNamespace(label=label, box_center=np.array(center, float),
                           box_axes=np.eye(3), box_extents=np.array([0.1, 0.2, 0.3]),
                           primitive="box", quality=0.8)


def test_labelled_cloud(camera_settings, ros2_params, rng):
    cloud = PointCloud(rng.normal(size=(4, 5, 3)).astype(np.float32),
                       rng.integers(0, 255, (4, 5, 3)).astype(np.uint8))
    labels = rng.integers(0, 9, (4, 5)).astype(np.uint32)
    msg = _received(PublishCloud, camera_settings, ros2_params, messages.CLOUD,
                    "/graphkit/labels", cloud=cloud, labels=labels, frame=_frame())
    got = messages.cloud_from_msg(msg)
    np.testing.assert_array_equal(got.points, cloud.points)
    np.testing.assert_array_equal(got.colors, cloud.colors)
    np.testing.assert_array_equal(got.labels, labels)
    assert messages.stamp_of(msg) == STAMP
    assert msg.header.frame_id == "camera_depth_optical_frame"


def test_detections_of_tabletop_objects(camera_settings, ros2_params):
    objects = [_obj(2, [0, 0, 1]), _obj(3, [0.2, 0, 1])]
    pose = np.eye(4)
    pose[:3, 3] = [0.2, 0.01, 1.0]
    dets = [Detection("unknown", np.eye(4), 0.0), Detection("mug", pose, 0.9)]
    msg = _received(PublishDetections, camera_settings, ros2_params, messages.DETECTIONS,
                    "/graphkit/detections", objects=objects, detections=dets,
                    frame=_frame())
    assert [d.id for d in msg.detections] == ["2", "3"]
    second = msg.detections[1]
    assert second.results[0].hypothesis.class_id == "mug"
    assert second.results[0].hypothesis.score == pytest.approx(0.9)
    assert second.results[0].pose.pose.position.y == pytest.approx(0.01)
    assert (second.bbox.size.x, second.bbox.size.z) == pytest.approx((0.1, 0.3))
    assert second.bbox.center.position.x == pytest.approx(0.2)


def test_detections_of_bin_picking_poses(camera_settings, ros2_params):
    from scipy.spatial.transform import Rotation
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    pose[:3, 3] = [0.1, -0.05, 0.8]
    msg = _received(PublishDetections, camera_settings, ros2_params, messages.DETECTIONS,
                    "/graphkit/detections", objects=None,
                    detections=[Detection("bracket_l", pose, 0.7)], frame=None)
    (d,) = msg.detections
    q = d.results[0].pose.pose.orientation
    got = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    np.testing.assert_allclose(got, pose[:3, :3], atol=1e-12)
    assert d.results[0].hypothesis.class_id == "bracket_l"
    assert messages.stamp_of(msg) > STAMP  # no frame: stamped now


def test_markers_of_objects_furniture_and_meshes(camera_settings, ros2_params):
    furniture = [SimpleNamespace(cls="chair", score=0.8, center=np.array([1.0, 2.0, 0.45]),
                                 size=np.array([0.5, 0.5, 0.9]), yaw=0.3)]
    mesh = SimpleNamespace(label=2, mesh=Mesh(np.array([[0, 0, 1], [0.1, 0, 1],
                                                        [0, 0.1, 1.0]]),
                                              np.array([[0, 1, 2]])))
    msg = _received(PublishMarkers, camera_settings, ros2_params, messages.MARKERS,
                    "/graphkit/markers", objects=[_obj(2, [0, 0, 1])], detections=None,
                    furniture=furniture, meshes=[mesh], frame=_frame())
    kinds = [(m.ns, m.type, m.action) for m in msg.markers]
    assert kinds[0][2] == results.DELETE_ALL
    assert ("objects", results.CUBE, results.ADD) in kinds
    assert ("labels", results.TEXT, results.ADD) in kinds
    chair = next(m for m in msg.markers if m.ns == "furniture")
    assert chair.header.frame_id == "map" and chair.scale.z == pytest.approx(0.9)
    assert next(m for m in msg.markers if m.ns == "furniture_labels").text == "chair 0.80"
    tri = next(m for m in msg.markers if m.type == results.TRIANGLES)
    assert len(tri.points) == 3 and tri.points[1].x == pytest.approx(0.1)


def test_octomap_as_octomap_server_sends_it(camera_settings, ros2_params, tmp_path):
    import pyoctomap
    occ = OccupancyMap(0.05, 0.7, 0.4, 0.12, 0.97)
    pts = np.array([[1.0, 0.0, 0.5], [1.0, 0.2, 0.5], [1.2, 0.0, 0.6]])
    occ.insert(pts, np.zeros(3), 5.0)
    msg = _received(PublishOctomap, camera_settings, ros2_params, messages.OCTOMAP,
                    "/graphkit/octomap", map=occ, frame=None)
    assert (msg.binary, msg.id, msg.resolution, msg.header.frame_id) == (
        True, "OcTree", 0.05, "map")
    # the data is OctoMap's binary stream: a .bt file's body, read back by OctoMap
    bt = tmp_path / "back.bt"
    head = f"# Octomap OcTree binary file\nid OcTree\nsize {occ.tree.size()}\nres 0.05\ndata\n"
    bt.write_bytes(head.encode() + msg.data.tobytes())
    tree = pyoctomap.OcTree(0.05)
    assert tree.readBinary(str(bt))
    for p in pts:
        node = tree.search(p)
        assert node is not None and tree.isNodeOccupied(node)


def test_bad_params_are_refused_when_the_cell_is_made():
    import pydantic
    with pytest.raises(pydantic.ValidationError, match="not a valid ROS 2 topic name"):
        PublishCloud(topic="/3d/labels")
    with pytest.raises(pydantic.ValidationError, match="not a valid ROS 2 topic name"):
        PublishMarkers(topic="a//b")
    with pytest.raises(pydantic.ValidationError):
        PublishOctomap(every=0)
