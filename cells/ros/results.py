"""graphkit's results as ROS messages: detections as ``vision_msgs/Detection3DArray``,
objects, furniture and meshes as ``visualization_msgs/MarkerArray`` (RViz, Foxglove), the
OctoMap as ``octomap_msgs/Octomap``.

Duck-typed on the result objects so this module needs none of the cells that make them:
table-top objects have ``label``, ``box_center``, ``box_axes`` (rows), ``box_extents``,
``primitive``; detections ``model``, ``pose`` (4, 4), ``score``; furniture ``cls``,
``score``, ``center``, ``size``, ``yaw`` (world frame); meshes ``label`` and ``mesh``
(``vertices``, ``triangles``).
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

from cells.ros.messages import DETECTIONS, MARKERS, OCTOMAP, header, new, pose_message

DELETE_ALL, ADD = 3, 0  # visualization_msgs/Marker actions
CUBE, TEXT, TRIANGLES = 1, 9, 11  # Marker types
_PALETTE = np.array([[0.90, 0.30, 0.24], [0.18, 0.55, 0.85], [0.30, 0.75, 0.35],
                     [0.95, 0.65, 0.15], [0.60, 0.35, 0.80], [0.10, 0.75, 0.75]])


def box_pose(center: np.ndarray, axes_rows: np.ndarray) -> np.ndarray:
    """4x4 pose of a box from its centre and its axes as rows (made right-handed)."""
    rot = np.asarray(axes_rows, np.float64).T.copy()
    if np.linalg.det(rot) < 0:
        rot[:, 2] *= -1
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, center
    return m


def yaw_pose(center: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = center
    return m


def _vector(v: Any) -> Any:
    return new("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))


def detections_message(stamp_ns: int, frame_id: str, objects: list | None = None,
                       detections: list | None = None) -> Any:
    """A Detection3DArray: one Detection3D per object (its upright box; the recognized
    model and score as the hypothesis when detections are given, in the same order), or
    per detection alone (bin picking: the pose, a zero-size box)."""
    hdr = header(stamp_ns, frame_id)
    out = []
    count = len(objects) if objects is not None else len(detections or [])
    for i in range(count):
        obj = objects[i] if objects is not None else None
        det = detections[i] if detections is not None and i < len(detections) else None
        if obj is not None:
            box = box_pose(obj.box_center, obj.box_axes)
            size, ident = np.asarray(obj.box_extents), str(obj.label)
            class_id = det.model if det is not None else str(obj.primitive)
        else:
            box, size, ident, class_id = np.asarray(det.pose), np.zeros(3), str(i), det.model
        pose = np.asarray(det.pose) if det is not None else box
        score = float(det.score) if det is not None else float(getattr(obj, "quality", 1.0))
        hyp = new("vision_msgs/msg/ObjectHypothesisWithPose",
                  hypothesis=new("vision_msgs/msg/ObjectHypothesis", class_id=class_id,
                                 score=score),
                  pose=new("geometry_msgs/msg/PoseWithCovariance", pose=pose_message(pose),
                           covariance=np.zeros(36)))
        bbox = new("vision_msgs/msg/BoundingBox3D", center=pose_message(box),
                   size=_vector(size))
        out.append(new("vision_msgs/msg/Detection3D", header=hdr, results=[hyp],
                       bbox=bbox, id=ident))
    return new(DETECTIONS, header=hdr, detections=out)


def _color(i: int, alpha: float = 0.6) -> Any:
    r, g, b = _PALETTE[i % len(_PALETTE)]
    return new("std_msgs/msg/ColorRGBA", r=float(r), g=float(g), b=float(b),
               a=float(alpha))


def _marker(hdr: Any, ns: str, ident: int, kind: int, pose: np.ndarray, scale: Any,
            color: Any, text: str = "", points: list | None = None) -> Any:
    duration = new("builtin_interfaces/msg/Duration", sec=0, nanosec=0)
    return new("visualization_msgs/msg/Marker", header=hdr, ns=ns, id=ident, type=kind,
               action=ADD, pose=pose_message(pose), scale=scale, color=color,
               lifetime=duration, frame_locked=False, points=points or [], colors=[],
               texture_resource="", texture=new("sensor_msgs/msg/CompressedImage",
                                                header=hdr, format="", data=np.zeros(
                                                    0, np.uint8)),
               uv_coordinates=[], text=text, mesh_resource="",
               mesh_file=new("visualization_msgs/msg/MeshFile", filename="",
                             data=np.zeros(0, np.uint8)),
               mesh_use_embedded_materials=False)


def markers_message(stamp_ns: int, frame_id: str, objects: list | None = None,
                    detections: list | None = None, furniture: list | None = None,
                    meshes: list | None = None, world_frame: str = "map") -> Any:
    """A MarkerArray: a DELETEALL first (the previous frame's markers go), then a box and
    a text label per object and per piece of furniture (furniture in ``world_frame``),
    and a triangle list per mesh."""
    hdr = header(stamp_ns, frame_id)
    clear = _marker(hdr, "", 0, CUBE, np.eye(4), _vector((1, 1, 1)), _color(0))
    clear.action = DELETE_ALL
    out = [clear]
    for i, obj in enumerate(objects or []):
        pose = box_pose(obj.box_center, obj.box_axes)
        det = detections[i] if detections is not None and i < len(detections) else None
        name = det.model if det is not None else str(obj.primitive)
        out.append(_marker(hdr, "objects", int(obj.label), CUBE, pose,
                           _vector(obj.box_extents), _color(int(obj.label))))
        top = pose.copy()
        top[:3, 3] = np.asarray(obj.box_center) - 0.6 * np.asarray(obj.box_axes[0]) * float(
            obj.box_extents[0])
        out.append(_marker(hdr, "labels", int(obj.label), TEXT, top, _vector((0, 0, 0.03)),
                           _color(int(obj.label), 1.0), f"{obj.label}: {name}"))
    whdr = header(stamp_ns, world_frame)
    for i, f in enumerate(furniture or []):
        pose = yaw_pose(f.center, f.yaw)
        out.append(_marker(whdr, "furniture", i, CUBE, pose, _vector(f.size), _color(i)))
        top = pose.copy()
        top[2, 3] += 0.5 * float(f.size[2]) + 0.1
        out.append(_marker(whdr, "furniture_labels", i, TEXT, top, _vector((0, 0, 0.1)),
                           _color(i, 1.0), f"{f.cls} {f.score:.2f}"))
    for m in meshes or []:
        tri = np.asarray(m.mesh.vertices)[np.asarray(m.mesh.triangles).reshape(-1)]
        points = [new("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]),
                      z=float(p[2])) for p in tri]
        out.append(_marker(hdr, "meshes", int(m.label), TRIANGLES, np.eye(4),
                           _vector((1, 1, 1)), _color(int(m.label), 0.9), points=points))
    return new(MARKERS, markers=out)


def octomap_message(tree: Any, resolution: float, stamp_ns: int, frame_id: str) -> Any:
    """An Octomap (binary, ``OcTree``) of a pyoctomap tree, as octomap_msgs'
    ``binaryMapToMsg`` makes it: the tree's binary data without the ``.bt`` header."""
    fd, path = tempfile.mkstemp(suffix=".bt")
    os.close(fd)
    try:
        tree.writeBinary(path)
        with open(path, "rb") as f:
            raw = f.read()
    finally:
        os.unlink(path)
    marker = raw.find(b"\ndata\n")
    data = raw[marker + 6:] if marker >= 0 else b""
    return new(OCTOMAP, header=header(stamp_ns, frame_id), binary=True, id="OcTree",
               resolution=float(resolution), data=np.frombuffer(data, np.int8).copy())
