"""ROS 1 and ROS 2 bags written here with rosbags play back frame-exact."""

import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from cells.errors import DataError
from cells.io.bag_writer import cloud_message, write_cloud_bag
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


def _write(path, store, clouds):
    write_cloud_bag(path, clouds, store)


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
    with pytest.raises(DataError, match=r"bad.bag: the record header at byte 13 declares "
                                        r"117901063 bytes, the file has 96 after it"):
        KinectSource(backend="rosbag", path=str(path)).start()
    # lengths that fit, over records rosbags cannot make sense of
    path.write_bytes(b"#ROSBAG V2.0\n" + struct.pack("<I", 8) + struct.pack("<I", 4)
                     + b"op=\x03" + struct.pack("<I", 0))
    with pytest.raises(DataError, match=r"bad.bag: not a readable ROS bag"):
        KinectSource(backend="rosbag", path=str(path)).start()


def test_lying_lengths_are_refused_before_anything_is_read(tmp_path):
    path = tmp_path / "lie.bag"
    _write(path, "ros1", _clouds(2))
    raw = bytearray(path.read_bytes())
    header_len = struct.unpack_from("<I", raw, 13)[0]
    raw[13 + 4 + header_len:13 + 8 + header_len] = struct.pack("<I", 2**31)  # its data
    path.write_bytes(bytes(raw))
    with pytest.raises(DataError, match=r"lie.bag: the record data at byte \d+ declares "
                                        r"2147483648 bytes"):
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
    msg = cloud_message(ts, pts, rgb, 10**9, ros1=True)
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
