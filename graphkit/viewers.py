"""Robotics viewers for tapped edges: Rerun recordings (``--rerun FILE.rrd``) and MCAP files
for Foxglove and ROS 2 tools (``--mcap FILE.mcap``).

Both are observers like :class:`~graphkit.taps.TapRecorder`: they wrap the producing
steps of the tapped ports and log each value on a ``frame`` time-line (Rerun) or with a
log time of 1 ms per frame index (MCAP, topic ``/cell/port``). Values convert
themselves with ``__graphkit_rerun__(rr)`` / ``__graphkit_foxglove__(fm)`` (the cell
library's clouds, frames, meshes, planes and object boxes do); numpy arrays become
images, depth images or points, numbers scalars, anything else JSON text.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np

from graphkit.errors import GraphkitError
from graphkit.graph import Graph
from graphkit.jsonable import to_jsonable
from graphkit.taps import PortObserver

FRAME_NS = 1_000_000  # MCAP log time per frame: 1 ms


class _Observer(PortObserver):
    """A viewer: logs every value of the tapped ports (one lock for all threads)."""

    def __init__(self, graph: Graph, taps: list[str]):
        if not taps:
            raise GraphkitError("a viewer logs the tapped edges: add --tap cell.port")
        super().__init__(graph, taps)
        self.lock = threading.Lock()


def _import(module: str, extra: str) -> Any:
    try:
        return __import__(module, fromlist=["_"])
    except ImportError as err:
        from graphkit.viz import MissingToolError
        raise MissingToolError(f"{module} is not installed: pip install "
                               f"'graphkit-rgbd[{extra}]'") from err


# -- Rerun --------------------------------------------------------------------------------------

def rerun_archetypes(value: Any, rr: Any) -> list[tuple[str, Any]]:
    """(sub-path, archetype) pairs for a value."""
    custom = getattr(value, "__graphkit_rerun__", None)
    if custom is not None:
        return custom(rr)
    if isinstance(value, list) and value and all(hasattr(v, "__graphkit_box__") for v in value):
        boxes = [v.__graphkit_box__() for v in value]
        return [("", rr.Boxes3D(centers=[b["center"] for b in boxes],
                                half_sizes=[b["half_size"] for b in boxes],
                                quaternions=[b["quaternion_xyzw"] for b in boxes],
                                labels=[b["label"] for b in boxes]))]
    if isinstance(value, np.ndarray):
        if value.ndim == 2 and value.shape[1] == 3 and value.shape[0] > 3:
            finite = value[np.isfinite(value).all(axis=1)]
            return [("", rr.Points3D(finite))]
        if value.ndim == 3 and value.shape[2] == 3 and value.dtype == np.uint8:
            return [("", rr.Image(value))]
        if value.ndim == 2:
            if value.dtype == bool or np.issubdtype(value.dtype, np.integer):
                return [("", rr.SegmentationImage(value.astype(np.uint16)))]
            return [("", rr.DepthImage(value.astype(np.float32), meter=1.0))]
    if isinstance(value, bool | int | float | np.number):
        return [("", rr.Scalars([float(value)]))]
    if isinstance(value, dict) and value and all(
            isinstance(v, bool | int | float | np.number) for v in value.values()):
        return [(str(k), rr.Scalars([float(v)])) for k, v in value.items()]
    try:
        text = json.dumps(to_jsonable(value), indent=1)
    except TypeError:
        text = repr(value)
    return [("", rr.TextDocument(text[:100_000]))]


class RerunLogger(_Observer):
    """Logs tapped edges to a Rerun recording file (open it with ``rerun FILE.rrd``)."""

    def __init__(self, graph: Graph, taps: list[str], path: str | Path):
        super().__init__(graph, taps)
        self.rr = _import("rerun", "viewers")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = self.rr.RecordingStream(f"graphkit-{graph.name}")
        self.stream.save(str(self.path))
        self.logged = 0

    def record(self, name: str, frame: int, value: Any) -> None:
        entity = name.replace(".", "/")
        with self.lock:  # one time-line cursor for all threads
            self.stream.set_time("frame", sequence=frame)
            for sub, archetype in rerun_archetypes(value, self.rr):
                self.stream.log(f"{entity}/{sub}" if sub else entity, archetype)
            self.logged += 1

    def close(self) -> None:
        self.stream.flush()
        self.stream.disconnect()


# -- MCAP / Foxglove ------------------------------------------------------------------------

def foxglove_message(value: Any, fm: Any) -> Any:
    """A Foxglove message for a value, or plain JSON data."""
    custom = getattr(value, "__graphkit_foxglove__", None)
    if custom is not None:
        return custom(fm)
    if isinstance(value, list) and value and all(hasattr(v, "__graphkit_box__") for v in value):
        return fm.SceneUpdate(entities=[fm.SceneEntity(frame_id="camera", id="objects", cubes=[
            cube_primitive(fm, v.__graphkit_box__()) for v in value])])
    if isinstance(value, np.ndarray):
        if value.ndim == 2 and value.shape[1] == 3 and value.shape[0] > 3:
            return point_cloud_message(fm, value)
        if value.ndim == 3 and value.shape[2] == 3 and value.dtype == np.uint8:
            return raw_image(fm, value, "rgb8")
        if value.ndim == 2:
            if value.dtype == bool or np.issubdtype(value.dtype, np.integer):
                return raw_image(fm, value.astype(np.uint16), "mono16")
            return raw_image(fm, value.astype(np.float32), "32FC1")
    return to_jsonable(value) if _jsonable(value) else {"repr": repr(value)[:10_000]}


def _jsonable(value: Any) -> bool:
    try:
        to_jsonable(value)
        return True
    except TypeError:
        return False


def raw_image(fm: Any, image: np.ndarray, encoding: str) -> Any:
    image = np.ascontiguousarray(image)
    return fm.RawImage(frame_id="camera", width=image.shape[1], height=image.shape[0],
                       encoding=encoding, step=image.strides[0], data=image.tobytes())


def point_cloud_message(fm: Any, xyz: np.ndarray, rgb: np.ndarray | None = None) -> Any:
    """foxglove.PointCloud of finite points: x, y, z float32 and, with colours, rgba."""
    xyz = np.asarray(xyz, np.float32).reshape(-1, 3)
    keep = np.isfinite(xyz).all(axis=1)
    f32 = fm.PackedElementFieldNumericType.Float32
    fields = [fm.PackedElementField(name=n, offset=4 * i, type=f32) for i, n in
              enumerate("xyz")]
    if rgb is None:
        data, stride = xyz[keep].tobytes(), 12
    else:
        u8 = fm.PackedElementFieldNumericType.Uint8
        fields += [fm.PackedElementField(name=n, offset=12 + i, type=u8)
                   for i, n in enumerate(("red", "green", "blue", "alpha"))]
        rec = np.zeros(int(keep.sum()), dtype=[("p", np.float32, 3), ("c", np.uint8, 4)])
        rec["p"] = xyz[keep]
        rec["c"][:, :3] = np.asarray(rgb, np.uint8).reshape(-1, 3)[keep]
        rec["c"][:, 3] = 255
        data, stride = rec.tobytes(), 16
    return fm.PointCloud(frame_id="camera", point_stride=stride, fields=fields, data=data)


def cube_primitive(fm: Any, box: dict[str, Any]) -> Any:
    x, y, z, w = box["quaternion_xyzw"]
    size = [2 * s for s in box["half_size"]]
    return fm.CubePrimitive(
        pose=fm.Pose(position=fm.Vector3(x=box["center"][0], y=box["center"][1],
                                         z=box["center"][2]),
                     orientation=fm.Quaternion(x=x, y=y, z=z, w=w)),
        size=fm.Vector3(x=size[0], y=size[1], z=size[2]),
        color=fm.Color(r=0.9, g=0.3, b=0.1, a=0.5))


class McapRecorder(_Observer):
    """Records tapped edges as MCAP: Foxglove schemas (PointCloud, RawImage, SceneUpdate)
    where they fit, JSON otherwise; topic ``/cell/port``, log time frame × 1 ms."""

    def __init__(self, graph: Graph, taps: list[str], path: str | Path):
        super().__init__(graph, taps)
        self.foxglove = _import("foxglove", "viewers")
        self.fm = _import("foxglove.messages", "viewers")
        self.channels_mod = _import("foxglove.channels", "viewers")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.context = self.foxglove.Context()
        self.writer = self.foxglove.open_mcap(str(self.path), allow_overwrite=True,
                                              context=self.context)
        self.channels: dict[str, Any] = {}
        self.logged = 0

    def _channel(self, topic: str, message: Any) -> Any:
        channel = self.channels.get(topic)
        if channel is None:
            if isinstance(message, dict):
                channel = self.foxglove.Channel(topic, message_encoding="json",
                                                context=self.context)
            else:
                cls = getattr(self.channels_mod, f"{type(message).__name__}Channel")
                channel = cls(topic, context=self.context)
            self.channels[topic] = channel
        return channel

    def record(self, name: str, frame: int, value: Any) -> None:
        message = foxglove_message(value, self.fm)
        if not type(message).__module__.startswith("foxglove") and \
                not isinstance(message, dict):
            message = {"value": message}  # JSON channels carry objects
        topic = "/" + name.replace(".", "/")
        with self.lock:
            self._channel(topic, message).log(message, log_time=max(frame, 0) * FRAME_NS)
            self.logged += 1

    def close(self) -> None:
        self.writer.close()
