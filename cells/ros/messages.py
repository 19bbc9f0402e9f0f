"""ROS message types, their RIHS01 type hashes and CDR, and conversions to and from
graphkit's data.

The typestore is ``rosbags``' ROS 2 Jazzy store with the messages it lacks registered from
their definitions: ``vision_msgs`` 4.x (detections) and ``octomap_msgs`` (maps). Decoders
take a message object (from a bag or the wire); encoders build one.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from cells.errors import DataError
from cells.io.pcd import unpack_rgb
from cells.types import Intrinsics, PointCloud

CLOUD = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
DETECTIONS = "vision_msgs/msg/Detection3DArray"
MARKERS = "visualization_msgs/msg/MarkerArray"
OCTOMAP = "octomap_msgs/msg/Octomap"

# definitions of the types rosbags does not ship (vision_msgs 4.x, octomap_msgs 2.x)
_EXTRA_TYPES = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose":
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D":
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox3D bbox\nstring id\n",
    "vision_msgs/msg/Detection3DArray":
        "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n",
    "octomap_msgs/msg/Octomap":
        "std_msgs/Header header\nbool binary\nstring id\nfloat64 resolution\nint8[] data\n",
}
# sensor_msgs/PointField datatypes
_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


@cache
def typestore() -> Any:
    """The ROS 2 Jazzy typestore with vision_msgs and octomap_msgs added."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    extra: dict[str, Any] = {}
    for name, text in _EXTRA_TYPES.items():
        extra.update(get_types_from_msg(text, name))
    store.register(extra)
    return store


@cache
def type_hash(msgtype: str) -> str:
    """The RIHS01 type hash ROS 2 (Iron and later) gives ``msgtype``."""
    return str(typestore().hash_rihs01(msgtype))


def serialize(msg: Any, msgtype: str) -> bytes:
    """CDR bytes (little-endian, with the 4-byte encapsulation header)."""
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """The message object of CDR ``data``; raises DataError when it does not decode."""
    try:
        return typestore().deserialize_cdr(data, msgtype)
    except Exception as err:  # rosbags raises struct, index and its own errors
        raise DataError(f"does not decode as {msgtype} ({type(err).__name__}: {err})"
                        ) from err


def new(msgtype: str, **fields: Any) -> Any:
    """A message object of ``msgtype``."""
    return typestore().types[msgtype](**fields)


# -- decoding -----------------------------------------------------------------------------
def cloud_from_msg(msg: Any) -> PointCloud:
    """Decode a PointCloud2 message: x/y/z, rgb or rgba, normals, label; organized when
    ``height > 1``. Raises DataError when its fields or sizes do not fit its data."""
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if f.datatype not in _FIELD_TYPES:
            raise DataError(f"PointCloud2 field '{f.name}' has unknown datatype {f.datatype}")
        size = np.dtype(_FIELD_TYPES[f.datatype]).itemsize * max(1, f.count)
        if f.offset + size > msg.point_step:
            raise DataError(f"PointCloud2 field '{f.name}' ends at byte {f.offset + size} "
                            f"of a {msg.point_step}-byte point")
        names.append(f.name)
        formats.append((endian + _FIELD_TYPES[f.datatype], (f.count,)) if f.count > 1
                       else endian + _FIELD_TYPES[f.datatype])
        offsets.append(f.offset)
    if len(set(names)) != len(names):
        raise DataError(f"PointCloud2 names a field twice: {names}")
    missing = {"x", "y", "z"} - set(names)
    if missing:
        raise DataError(f"PointCloud2 has no {'/'.join(sorted(missing))} field")
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                      "itemsize": msg.point_step})
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.row_step * h > data.size or msg.point_step * w > msg.row_step:
        raise DataError(f"PointCloud2 of {w}x{h} points needs {msg.row_step * h} bytes; "
                        f"the message has {data.size}")
    if msg.row_step == msg.point_step * w:
        pts = data[: h * msg.row_step].view(dtype).reshape(h, w)
    else:
        rows = np.lib.stride_tricks.as_strided(data, (h, msg.row_step), (msg.row_step, 1))
        pts = np.stack([rows[r, : w * msg.point_step].view(dtype) for r in range(h)])
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], -1).astype(np.float32)
    colors = next((unpack_rgb(pts[k].astype(pts[k].dtype.newbyteorder("=")).reshape(-1))
                   .reshape(h, w, 3) for k in ("rgb", "rgba") if k in names), None)
    normals = (np.stack([pts["normal_x"], pts["normal_y"], pts["normal_z"]], -1)
               if {"normal_x", "normal_y", "normal_z"} <= set(names) else None)
    labels = pts["label"].astype(np.uint32) if "label" in names else None
    if h == 1:
        return PointCloud(xyz[0], None if colors is None else colors[0],
                          None if normals is None else normals[0],
                          None if labels is None else labels[0])
    return PointCloud(xyz, colors, normals, labels)


def depth_from_msg(msg: Any) -> np.ndarray:
    """Decode a depth Image (16UC1 mm, 32FC1 m) to (H, W) float32 metres, NaN for none."""
    h, w, enc = int(msg.height), int(msg.width), msg.encoding.upper()
    kinds = {"16UC1": np.uint16, "MONO16": np.uint16, "32FC1": np.float32}
    if enc not in kinds:
        raise DataError(f"depth Image encoding '{msg.encoding}' is not 16UC1 or 32FC1")
    dt = np.dtype(kinds[enc]).newbyteorder(">" if msg.is_bigendian else "<")
    raw = _image_rows(msg, dt.itemsize).view(dt).reshape(h, w)
    if dt.kind == "u":
        return np.where(raw > 0, raw.astype(np.float32) / 1000.0, np.nan).astype(np.float32)
    out = raw.astype(np.float32)
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def color_from_msg(msg: Any) -> np.ndarray:
    """Decode a colour Image (rgb8, bgr8, rgba8, bgra8) to (H, W, 3) uint8 RGB."""
    enc = msg.encoding.lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}
    if enc not in channels:
        raise DataError(f"colour Image encoding '{msg.encoding}' is not rgb8, bgr8, rgba8 "
                        "or bgra8")
    n = channels[enc]
    px = _image_rows(msg, n).reshape(int(msg.height), int(msg.width), n)[..., :3]
    return np.ascontiguousarray(px[..., ::-1] if enc.startswith("bgr") else px)


def _image_rows(msg: Any, pixel_bytes: int) -> np.ndarray:
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.step * h > data.size or msg.step < w * pixel_bytes:
        raise DataError(f"Image {w}x{h} ({msg.encoding}) needs {msg.step * h} bytes; "
                        f"the message has {data.size}")
    rows = data[: msg.step * h].reshape(h, msg.step)[:, : w * pixel_bytes]
    return np.ascontiguousarray(rows)


def intrinsics_from_msg(msg: Any) -> Intrinsics:
    """The pinhole camera of a CameraInfo (ROS 2 ``k`` or ROS 1 ``K``)."""
    k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64)
    if not (k[0] > 0 and k[4] > 0 and msg.width > 0 and msg.height > 0):
        raise DataError(f"CameraInfo {msg.width}x{msg.height} has no pinhole camera "
                        f"(fx {k[0]}, fy {k[4]})")
    return Intrinsics(int(msg.width), int(msg.height), float(k[0]), float(k[4]),
                      float(k[2]), float(k[5]))


def stamp_of(msg: Any, fallback_ns: int = 0) -> int:
    """The header stamp of ``msg`` in nanoseconds (``fallback_ns`` without one)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    sec, nsec = getattr(stamp, "sec", None), getattr(stamp, "nanosec", None)
    if sec is None or nsec is None:
        return fallback_ns
    return int(sec) * 10**9 + int(nsec)


def cdr_stamp(payload: bytes, fallback_ns: int = 0) -> int:
    """The header stamp (ns) of a CDR message whose first field is a std_msgs/Header,
    read without decoding the rest; ``fallback_ns`` when the bytes are too short."""
    if len(payload) < 12:
        return fallback_ns
    order = "little" if payload[1] & 1 else "big"
    sec = int.from_bytes(payload[4:8], order, signed=True)
    return sec * 10**9 + int.from_bytes(payload[8:12], order)


# -- encoding -----------------------------------------------------------------------------
def header(stamp_ns: int, frame_id: str) -> Any:
    t = new("builtin_interfaces/msg/Time", sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return new("std_msgs/msg/Header", stamp=t, frame_id=frame_id)


def cloud_message(cloud: PointCloud, stamp_ns: int, frame_id: str,
                  labels: np.ndarray | None = None) -> Any:
    """A PointCloud2 of ``cloud`` (organized: height H; unorganized: height 1): fields
    x y z (float32 metres), rgb (packed uint32) when it has colours, label (uint32) when
    given or carried; little-endian, rows without padding."""
    pts = cloud.points.reshape(-1, 3)
    lead = cloud.points.shape[:-1]
    h, w = (lead if len(lead) == 2 else (1, lead[0]))
    labels = cloud.labels if labels is None else labels
    fields = [("x", "<f4", 7), ("y", "<f4", 7), ("z", "<f4", 7)]
    if cloud.colors is not None:
        fields.append(("rgb", "<u4", 6))
    if labels is not None:
        fields.append(("label", "<u4", 6))
    packed = np.empty(h * w, dtype=[(n, t) for n, t, _ in fields])
    packed["x"], packed["y"], packed["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if cloud.colors is not None:
        c = cloud.colors.reshape(-1, 3).astype(np.uint32)
        packed["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    if labels is not None:
        packed["label"] = np.asarray(labels, np.uint32).reshape(-1)
    step = packed.dtype.itemsize
    point_fields = [new("sensor_msgs/msg/PointField", name=n, offset=4 * i, datatype=d,
                        count=1) for i, (n, _, d) in enumerate(fields)]
    return new(CLOUD, header=header(stamp_ns, frame_id), height=h, width=w,
               fields=point_fields, is_bigendian=False, point_step=step, row_step=step * w,
               data=packed.view(np.uint8), is_dense=bool(np.isfinite(pts).all()))


def depth_message(depth: np.ndarray, stamp_ns: int, frame_id: str,
                  encoding: str = "32FC1") -> Any:
    """A depth Image of ``depth`` (H, W) metres: 32FC1 metres (NaN for none), or 16UC1
    millimetres (0 for none), the two a Kinect driver publishes."""
    h, w = depth.shape
    if encoding == "16UC1":
        mm = np.where(np.isfinite(depth), np.round(depth * 1000.0), 0).clip(0, 65535)
        data, step = mm.astype("<u2").view(np.uint8).reshape(-1), 2 * w
    elif encoding == "32FC1":
        data = np.ascontiguousarray(depth, "<f4").view(np.uint8).reshape(-1)
        step = 4 * w
    else:
        raise ValueError(f"depth encoding '{encoding}' is not 16UC1 or 32FC1")
    return new(IMAGE, header=header(stamp_ns, frame_id), height=h, width=w,
               encoding=encoding, is_bigendian=0, step=step, data=data)


def color_message(color: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """An rgb8 Image of ``color`` (H, W, 3) uint8."""
    h, w = color.shape[:2]
    return new(IMAGE, header=header(stamp_ns, frame_id), height=h, width=w,
               encoding="rgb8", is_bigendian=0, step=3 * w,
               data=np.ascontiguousarray(color, np.uint8).reshape(-1))


def camera_info_message(k: Intrinsics, stamp_ns: int, frame_id: str) -> Any:
    """A CameraInfo of the pinhole ``k`` (no distortion)."""
    kk = np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], np.float64)
    pp = np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0], np.float64)
    roi = new("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0,
              width=0, do_rectify=False)
    return new(INFO, header=header(stamp_ns, frame_id), height=k.height, width=k.width,
               distortion_model="plumb_bob", d=np.zeros(5), k=kk,
               r=np.eye(3).reshape(-1), p=pp, binning_x=0, binning_y=0, roi=roi)


def pose_message(matrix: np.ndarray) -> Any:
    """A geometry_msgs/Pose of a 4x4 rigid transform."""
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(matrix[:3, :3]).as_quat()
    t = matrix[:3, 3]
    return new("geometry_msgs/msg/Pose",
               position=new("geometry_msgs/msg/Point", x=float(t[0]), y=float(t[1]),
                            z=float(t[2])),
               orientation=new("geometry_msgs/msg/Quaternion", x=float(x), y=float(y),
                               z=float(z), w=float(w)))


def transform_message(matrix: np.ndarray, stamp_ns: int, parent: str, child: str) -> Any:
    """A TransformStamped: the pose of frame ``child`` in frame ``parent``."""
    pose = pose_message(matrix)
    p = pose.position
    return new("geometry_msgs/msg/TransformStamped", header=header(stamp_ns, parent),
               child_frame_id=child,
               transform=new("geometry_msgs/msg/Transform",
                             translation=new("geometry_msgs/msg/Vector3", x=p.x, y=p.y,
                                             z=p.z),
                             rotation=pose.orientation))


def tf_message(transforms: list[Any]) -> Any:
    return new(TF, transforms=transforms)


def matrix_of_transform(t: Any) -> np.ndarray:
    """The 4x4 matrix of a geometry_msgs/Transform; DataError for a non-unit quaternion."""
    from scipy.spatial.transform import Rotation
    q = np.array([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w], np.float64)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or abs(norm - 1.0) > 1e-3:
        raise DataError(f"transform rotation is not a unit quaternion (norm {norm:.4g})")
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    m[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
    if not np.isfinite(m).all():
        raise DataError("transform translation is not finite")
    return m
