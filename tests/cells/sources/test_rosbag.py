"""ROS 1 and ROS 2 bags written here with rosbags play back frame-exact."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from cells.errors import DataError
from cells.sources.kinect import KinectSource

H, W = 6, 8


def _clouds(n=3):
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        pts = rng.uniform(0.5, 3.0, (H, W, 3)).astype(np.float32)
        pts[0, :3] = np.nan
        rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        out.append((pts, rgb))
    return out


def _cloud_msg(ts, pts, rgb, stamp_ns, store):
    PointField = ts.types["sensor_msgs/msg/PointField"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Cloud = ts.types["sensor_msgs/msg/PointCloud2"]
    packed = np.zeros((H, W), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                      ("rgb", "<u4")])
    packed["x"], packed["y"], packed["z"] = pts[..., 0], pts[..., 1], pts[..., 2]
    c = rgb.astype(np.uint32)
    packed["rgb"] = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
    fields = [PointField(name=n, offset=4 * i, datatype=7 if n != "rgb" else 6, count=1)
              for i, n in enumerate(("x", "y", "z", "rgb"))]
    header_kw = dict(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                     frame_id="camera")
    if store == "ros1":
        header_kw["seq"] = 0
    return Cloud(header=Header(**header_kw), height=H, width=W, fields=fields,
                 is_bigendian=False, point_step=16, row_step=16 * W,
                 data=np.frombuffer(packed.tobytes(), np.uint8), is_dense=False)


def _write(path, store, clouds):
    if store == "ros1":
        from rosbags.rosbag1 import Writer
        ts = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer
        ts = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(path, version=8)
    with writer:
        conn = writer.add_connection("/camera/depth/points", "sensor_msgs/msg/PointCloud2",
                                     typestore=ts)
        for i, (pts, rgb) in enumerate(clouds):
            stamp = 1_700_000_000_000_000_000 + i * 33_000_000
            msg = _cloud_msg(ts, pts, rgb, stamp, store)
            data = (ts.serialize_ros1(msg, conn.msgtype) if store == "ros1"
                    else ts.serialize_cdr(msg, conn.msgtype))
            writer.write(conn, stamp, data)


@pytest.mark.parametrize("store,name", [("ros1", "cam.bag"), ("ros2", "cam_ros2")])
def test_bag_plays_back_frame_exact(tmp_path, store, name):
    clouds = _clouds()
    path = tmp_path / name
    _write(path, store, clouds)
    cell = KinectSource(backend="rosbag", path=str(path))
    cell.start()
    for i, (pts, rgb) in enumerate(clouds):
        out = cell.process()
        np.testing.assert_array_equal(out["cloud"].points, pts)
        np.testing.assert_array_equal(out["cloud"].colors, rgb)
        assert out["frame"].index == i
        assert out["frame"].timestamp == pytest.approx(1.7e9 + i * 0.033)
    from graphkit import EndOfStream
    with pytest.raises(EndOfStream):
        cell.process()
    cell.stop()


def test_bag_depth_images_with_camera_info(tmp_path):
    from rosbags.rosbag2 import Writer
    ts = get_typestore(Stores.ROS2_HUMBLE)
    Image, Info = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    RoI = ts.types["sensor_msgs/msg/RegionOfInterest"]
    depth_mm = np.arange(H * W, dtype=np.uint16).reshape(H, W) + 500
    depth_mm[0, 0] = 0
    header = Header(stamp=Time(sec=5, nanosec=0), frame_id="camera")
    k = np.array([100.0, 0, 3.5, 0, 100.0, 2.5, 0, 0, 1])
    info = Info(header=header, height=H, width=W, distortion_model="plumb_bob",
                d=np.zeros(5), k=k, r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0,
                binning_y=0, roi=RoI(x_offset=0, y_offset=0, height=0, width=0,
                                     do_rectify=False))
    img = Image(header=header, height=H, width=W, encoding="16UC1", is_bigendian=0,
                step=2 * W, data=np.frombuffer(depth_mm.tobytes(), np.uint8))
    path = tmp_path / "depth_bag"
    with Writer(path, version=8) as w:
        ci = w.add_connection("/camera/depth/camera_info", Info.__msgtype__, typestore=ts)
        di = w.add_connection("/camera/depth/image_raw", Image.__msgtype__, typestore=ts)
        w.write(ci, 5 * 10**9, ts.serialize_cdr(info, Info.__msgtype__))
        w.write(di, 5 * 10**9, ts.serialize_cdr(img, Image.__msgtype__))
    cell = KinectSource(backend="rosbag", path=str(path))
    cell.start()
    frame = cell.process()["frame"]
    assert np.isnan(frame.depth[0, 0])
    np.testing.assert_allclose(frame.depth[1:, :], depth_mm[1:, :] / 1000.0, rtol=1e-6)
    assert frame.intrinsics.fx == 100.0 and frame.intrinsics.cy == 2.5


def test_bag_with_unknown_topic_lists_topics(tmp_path):
    path = tmp_path / "cam.bag"
    _write(path, "ros1", _clouds(1))
    cell = KinectSource(backend="rosbag", path=str(path), topic="/nope")
    with pytest.raises(DataError, match=r"no topic '/nope'; topics: /camera/depth/points "
                                        r"\(sensor_msgs/msg/PointCloud2\)"):
        cell.start()


def test_corrupt_bag_is_a_data_error(tmp_path):
    path = tmp_path / "bad.bag"
    path.write_bytes(b"#ROSBAG V2.0\n" + b"\x07" * 100)
    with pytest.raises(DataError, match=r"bad.bag: not a readable ROS bag"):
        KinectSource(backend="rosbag", path=str(path)).start()


def test_truncated_bag_is_a_data_error_and_stops_cleanly(tmp_path):
    path = tmp_path / "cut.bag"
    _write(path, "ros1", _clouds(2))
    path.write_bytes(path.read_bytes()[:13])  # found by the fuzz tests: a reader left open
    cell = KinectSource(backend="rosbag", path=str(path))
    with pytest.raises(DataError, match="not a readable ROS bag"):
        cell.start()
    cell.stop()


def test_inconsistent_cloud_message_is_a_data_error(tmp_path):
    from rosbags.rosbag1 import Writer
    ts = get_typestore(Stores.ROS1_NOETIC)
    pts, rgb = _clouds(1)[0]
    msg = _cloud_msg(ts, pts, rgb, 10**9, "ros1")
    bad = ts.types["sensor_msgs/msg/PointField"](name="x", offset=250, datatype=7, count=1)
    msg.fields[0] = bad  # found by fuzzing: a field beyond point_step
    path = tmp_path / "bad.bag"
    with Writer(path) as w:
        conn = w.add_connection("/pts", msg.__msgtype__, typestore=ts)
        w.write(conn, 10**9, ts.serialize_ros1(msg, conn.msgtype))
    cell = KinectSource(backend="rosbag", path=str(path))
    cell.start()
    with pytest.raises(DataError, match="message 0 on /pts is not a consistent"):
        cell.process()
    cell.stop()
