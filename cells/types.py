"""Data types that flow between cells: numpy arrays with documented shapes, dtypes and units.

Conventions everywhere: metres; camera frame x right, y down, z forward (as the Kinect and
PCL); NaN marks a missing depth/point; an *organized* cloud keeps the image shape
``(H, W, 3)``; labels follow PCL/mOSD (0 nothing or NaN, 1 supporting plane, 2.. objects).
Constructors check shapes and dtypes and say precisely what is wrong; conversions to and
from Open3D are cheap (Open3D imported only when they are called).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


def _as(array: Any, dtype: Any, name: str) -> np.ndarray:
    arr = np.asarray(array)
    if arr.dtype != dtype:
        if np.issubdtype(dtype, np.floating) and not np.issubdtype(arr.dtype, np.number):
            raise ValueError(f"{name} must be numeric; got dtype {arr.dtype}")
        arr = arr.astype(dtype)
    return arr


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: image size in pixels, focal lengths and principal point in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def kinect_v1(cls, width: int = 640, height: int = 480) -> Intrinsics:
        """The Kinect v1 depth camera (f ≈ 580 px at 640×480), scaled to ``width``."""
        s = width / 640.0
        return cls(width, height, 580.0 * s, 580.0 * s, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def from_cloud(cls, points: np.ndarray) -> Intrinsics:
        """The camera of an organized cloud (H, W, 3), fitted from u = fx·x/z + cx and
        v = fy·y/z + cy on every 4th pixel; the Kinect v1's when too few are finite."""
        h, w = points.shape[:2]
        s = points[::4, ::4]
        vv, uu = np.mgrid[0:h:4, 0:w:4]
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(s).all(axis=-1) & (s[..., 2] > 0)
        if ok.sum() < 10:
            return cls.kinect_v1(w, h)
        fit = []
        for coord, pix in ((0, uu), (1, vv)):
            a = np.column_stack([(s[..., coord] / s[..., 2])[ok], np.ones(int(ok.sum()))])
            fit.append(np.linalg.lstsq(a, pix[ok].astype(np.float64), rcond=None)[0])
        (fx, cx), (fy, cy) = fit
        if fx <= 0 or fy <= 0:
            return cls.kinect_v1(w, h)
        return cls(w, h, float(fx), float(fy), float(cx), float(cy))

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 camera matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float32 ray directions with z = 1 through each pixel centre."""
        u = (np.arange(self.width, dtype=np.float32) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float32) - self.cy) / self.fy
        rays = np.empty((self.height, self.width, 3), np.float32)
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays

    def pixel_index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flat pixel index v·W + u, inside) per camera-frame point (N, 3), metres: the
        pixel each projects to (nearest centre) and whether it lands in the image in front
        of the camera (index 0 where not)."""
        z = points[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.round(self.fx * points[:, 0] / z + self.cx)
            v = np.round(self.fy * points[:, 1] / z + self.cy)
            inside = (z > 0) & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        flat = np.where(inside, v * self.width + u, 0).astype(np.int64)
        return flat, inside

    def as_dict(self) -> dict[str, float]:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy}


@dataclass(eq=False)
class PointCloud:
    """A point cloud, organized ``(H, W, 3)`` or unorganized ``(N, 3)``.

    Attributes
    ----------
    points : float32, metres, NaN where missing.
    colors : uint8 RGB of the same leading shape, or None.
    normals : float32 unit vectors of the same leading shape, or None.
    labels : uint32 of the leading shape (``(H, W)`` or ``(N,)``), or None.
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None
    labels: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.points = _as(self.points, np.float32, "points")
        p = self.points
        _check(p.ndim in (2, 3) and p.shape[-1] == 3,
               f"points must have shape (N, 3) or (H, W, 3); got {p.shape}")
        lead = p.shape[:-1]
        if self.colors is not None:
            self.colors = _as(self.colors, np.uint8, "colors")
            _check(self.colors.shape == lead + (3,),
                   f"colors must have shape {lead + (3,)} like points; got {self.colors.shape}")
        if self.normals is not None:
            self.normals = _as(self.normals, np.float32, "normals")
            _check(self.normals.shape == p.shape,
                   f"normals must have shape {p.shape} like points; got {self.normals.shape}")
        if self.labels is not None:
            self.labels = _as(self.labels, np.uint32, "labels")
            _check(self.labels.shape == lead,
                   f"labels must have shape {lead}; got {self.labels.shape}")

    @property
    def organized(self) -> bool:
        return self.points.ndim == 3

    @property
    def shape(self) -> tuple[int, ...]:
        """``(H, W)`` when organized, else ``(N,)``."""
        return self.points.shape[:-1]

    def __len__(self) -> int:
        return int(np.prod(self.shape))

    def valid_mask(self) -> np.ndarray:
        """bool mask of the leading shape: True where the point is finite."""
        p = self.points
        with np.errstate(invalid="ignore", over="ignore"):
            return np.isfinite(p[..., 0] + p[..., 1] + p[..., 2])

    def flat(self) -> PointCloud:
        """An unorganized view (no copy) of the same arrays."""
        if not self.organized:
            return self
        n = len(self)
        return PointCloud(self.points.reshape(n, 3),
                          None if self.colors is None else self.colors.reshape(n, 3),
                          None if self.normals is None else self.normals.reshape(n, 3),
                          None if self.labels is None else self.labels.reshape(n))

    def select(self, mask_or_indices: np.ndarray) -> PointCloud:
        """An unorganized cloud of the chosen points (bool mask of the leading shape, or
        indices into the flattened cloud)."""
        flat = self.flat()
        sel = np.asarray(mask_or_indices)
        if sel.dtype == bool:
            sel = sel.reshape(-1)
        return PointCloud(flat.points[sel],
                          None if flat.colors is None else flat.colors[sel],
                          None if flat.normals is None else flat.normals[sel],
                          None if flat.labels is None else flat.labels[sel])

    def finite(self) -> PointCloud:
        """The finite points only, unorganized."""
        return self.select(self.valid_mask())

    def __graphkit_preview__(self) -> dict[str, Any]:
        """3D scatter for the HTML report: coloured by labels, else by colour."""
        from graphkit.preview import points_preview
        return points_preview(self.points, self.colors, self.labels)

    def _display_colors(self) -> np.ndarray | None:
        from graphkit.preview import label_colors
        if self.labels is not None:
            return label_colors(self.labels)
        return self.colors

    def __graphkit_rerun__(self, rr: Any) -> list[tuple[str, Any]]:
        """Finite points coloured by labels (else colours), with class ids from labels."""
        flat = self.flat()
        keep = flat.valid_mask()
        colors = self._display_colors()
        kwargs: dict[str, Any] = {}
        if colors is not None:
            kwargs["colors"] = colors.reshape(-1, 3)[keep]
        if flat.labels is not None:
            kwargs["class_ids"] = flat.labels[keep].astype(np.uint16)
        return [("", rr.Points3D(flat.points[keep], **kwargs))]

    def __graphkit_foxglove__(self, fm: Any) -> Any:
        from graphkit.viewers import point_cloud_message
        return point_cloud_message(fm, self.points, self._display_colors())

    def to_open3d(self) -> Any:
        """An ``open3d.geometry.PointCloud`` of the finite points (colors/normals kept)."""
        from cells.o3d import open3d as o3d
        pts = self.finite()
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.points.astype(np.float64)))
        if pts.colors is not None:
            pc.colors = o3d.utility.Vector3dVector(pts.colors.astype(np.float64) / 255.0)
        if pts.normals is not None:
            pc.normals = o3d.utility.Vector3dVector(pts.normals.astype(np.float64))
        return pc

    @classmethod
    def from_open3d(cls, pc: Any) -> PointCloud:
        pts = np.asarray(pc.points, dtype=np.float32)
        colors = (np.clip(np.asarray(pc.colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
                  if pc.has_colors() else None)
        normals = np.asarray(pc.normals, dtype=np.float32) if pc.has_normals() else None
        return cls(pts, colors, normals)

    def __repr__(self) -> str:
        extra = [n for n in ("colors", "normals", "labels") if getattr(self, n) is not None]
        kind = "organized" if self.organized else "unorganized"
        return (f"PointCloud({kind} {self.shape}, {int(self.valid_mask().sum())} valid"
                + (", " + ", ".join(extra) if extra else "") + ")")


@dataclass(eq=False)
class RGBDFrame:
    """One depth frame with optional registered color.

    depth : (H, W) float32 metres, NaN where the sensor returned nothing.
    color : (H, W, 3) uint8 RGB registered to depth, or None.
    intrinsics : the depth camera.
    pose : (4, 4) float64 camera-to-world transform, or None when unknown.
    timestamp : seconds; index : frame number in its stream.
    stamp_ns : the sensor message's stamp exactly (ROS header, nanoseconds), when the
    frame came from one: results published for the frame carry it back.
    """

    depth: np.ndarray
    intrinsics: Intrinsics
    color: np.ndarray | None = None
    pose: np.ndarray | None = None
    timestamp: float = 0.0
    index: int = 0
    stamp_ns: int | None = None

    def __post_init__(self) -> None:
        self.depth = _as(self.depth, np.float32, "depth")
        h, w = self.intrinsics.height, self.intrinsics.width
        _check(self.depth.shape == (h, w),
               f"depth must have shape ({h}, {w}) as the intrinsics say; got {self.depth.shape}")
        if self.color is not None:
            self.color = _as(self.color, np.uint8, "color")
            _check(self.color.shape == (h, w, 3),
                   f"color must have shape ({h}, {w}, 3); got {self.color.shape}")
        if self.pose is not None:
            self.pose = _as(self.pose, np.float64, "pose")
            _check(self.pose.shape == (4, 4), f"pose must be 4x4; got {self.pose.shape}")

    tap_suffix: ClassVar[str] = ".npz"

    def save_tap(self, path: str | Path) -> None:
        """Write as NPZ: depth, color, pose, intrinsics, timestamp and index."""
        arrays = {"depth": self.depth, "intrinsics": np.array(
            [self.intrinsics.width, self.intrinsics.height, self.intrinsics.fx,
             self.intrinsics.fy, self.intrinsics.cx, self.intrinsics.cy], np.float64),
                  "timestamp": np.float64(self.timestamp), "index": np.int64(self.index)}
        if self.stamp_ns is not None:
            arrays["stamp_ns"] = np.int64(self.stamp_ns)
        if self.color is not None:
            arrays["color"] = self.color
        if self.pose is not None:
            arrays["pose"] = self.pose
        _save_npz(path, arrays)

    @classmethod
    def load_tap(cls, path: str | Path) -> RGBDFrame:
        with np.load(path, allow_pickle=False) as z:
            w, h, fx, fy, cx, cy = z["intrinsics"].tolist()
            return cls(z["depth"], Intrinsics(int(w), int(h), fx, fy, cx, cy),
                       z.get("color", None),
                       z.get("pose", None), float(z["timestamp"]),
                       int(z["index"]),
                       int(z["stamp_ns"]) if "stamp_ns" in z else None)

    def __graphkit_preview__(self) -> dict[str, Any]:
        """Depth and colour images for the HTML report."""
        from graphkit.preview import image_preview
        items = [{"title": "depth (m)", **image_preview(self.depth, "depth")}]
        if self.color is not None:
            items.append({"title": "color", **image_preview(self.color, "rgb")})
        return {"kind": "group", "items": items}

    def __graphkit_rerun__(self, rr: Any) -> list[tuple[str, Any]]:
        """Depth (metres) and colour images under one pinhole camera."""
        k = self.intrinsics
        out = [("", rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                               width=k.width, height=k.height)),
               ("depth", rr.DepthImage(self.depth, meter=1.0))]
        if self.color is not None:
            out.append(("color", rr.Image(self.color)))
        return out

    def __graphkit_foxglove__(self, fm: Any) -> Any:
        from graphkit.viewers import raw_image
        return raw_image(fm, self.depth, "32FC1")

    def to_cloud(self, labels: np.ndarray | None = None) -> PointCloud:
        """The organized cloud ``(H, W, 3)`` in the camera frame (NaN where depth is)."""
        points = self.intrinsics.pixel_rays() * self.depth[..., None]
        return PointCloud(points, self.color, None, labels)


@dataclass(eq=False)
class Mesh:
    """A triangle mesh: vertices (V, 3) float64 metres, triangles (T, 3) int32."""

    vertices: np.ndarray
    triangles: np.ndarray
    vertex_colors: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.vertices = _as(self.vertices, np.float64, "vertices")
        self.triangles = _as(self.triangles, np.int32, "triangles")
        _check(self.vertices.ndim == 2 and self.vertices.shape[1] == 3,
               f"vertices must be (V, 3); got {self.vertices.shape}")
        _check(self.triangles.ndim == 2 and self.triangles.shape[1] == 3,
               f"triangles must be (T, 3); got {self.triangles.shape}")
        if len(self.triangles):
            _check(int(self.triangles.min()) >= 0 and
                   int(self.triangles.max()) < len(self.vertices),
                   "triangles index vertices that do not exist")

    tap_suffix: ClassVar[str] = ".ply"

    def save_tap(self, path: str | Path) -> None:
        """Write as PLY (through Open3D)."""
        from cells.o3d import open3d as o3d
        if not o3d.io.write_triangle_mesh(str(path), self.to_open3d(), write_ascii=False):
            raise OSError(f"could not write {path}")

    @classmethod
    def load_tap(cls, path: str | Path) -> Mesh:
        from cells.o3d import open3d as o3d
        return cls.from_open3d(o3d.io.read_triangle_mesh(str(path)))

    def __graphkit_rerun__(self, rr: Any) -> list[tuple[str, Any]]:
        kwargs = {}
        if self.vertex_colors is not None:
            kwargs["vertex_colors"] = self.vertex_colors
        return [("", rr.Mesh3D(vertex_positions=self.vertices,
                               triangle_indices=self.triangles, **kwargs))]

    def __graphkit_foxglove__(self, fm: Any) -> Any:
        points = [fm.Point3(x=float(x), y=float(y), z=float(z))
                  for x, y, z in self.vertices[self.triangles.reshape(-1)]]
        return fm.SceneUpdate(entities=[fm.SceneEntity(frame_id="camera", id="mesh",
                              triangles=[fm.TriangleListPrimitive(points=points)])])

    def transformed(self, transform: np.ndarray) -> Mesh:
        """A copy with vertices mapped by the (4, 4) rigid transform."""
        v = self.vertices @ transform[:3, :3].T + transform[:3, 3]
        return Mesh(v, self.triangles, self.vertex_colors)

    def to_open3d(self) -> Any:
        from cells.o3d import open3d as o3d
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(self.vertices),
                                      o3d.utility.Vector3iVector(self.triangles))
        if self.vertex_colors is not None:
            m.vertex_colors = o3d.utility.Vector3dVector(self.vertex_colors)
        return m

    @classmethod
    def from_open3d(cls, mesh: Any) -> Mesh:
        colors = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else None
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.triangles), colors)


@dataclass(eq=False)
class Detection:
    """A recognized object: model id, (4, 4) pose in the camera frame (metres), score."""

    model: str
    pose: np.ndarray
    score: float = 1.0

    def as_dict(self) -> dict[str, Any]:
        return {"model": self.model, "pose": np.asarray(self.pose).tolist(),
                "score": float(self.score)}


@dataclass(eq=False)
class ObjectTruth:
    """Ground truth of one object in a frame.

    label : its instance label in ``GroundTruth.labels`` (≥ 2).
    model : model id (e.g. ``box``, ``bracket_l``); category : ``box``, ``cylinder`` …
    pose : (4, 4) object-to-camera transform; mesh : complete mesh in the object frame.
    visible_fraction : visible pixels / pixels it would cover with nothing in front.
    """

    label: int
    model: str
    category: str
    pose: np.ndarray
    mesh: Mesh | None = None
    visible_fraction: float = float("nan")
    pixels: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "model": self.model, "category": self.category,
                "pose": np.asarray(self.pose).tolist(),
                "visible_fraction": float(self.visible_fraction), "pixels": int(self.pixels)}


@dataclass(eq=False)
class GroundTruth:
    """What a frame really shows (from simulation or labelled data).

    labels : (H, W) uint32 — 0 nothing/NaN, 1 supporting plane, ≥ 2 objects (mOSD).
    objects : one :class:`ObjectTruth` per object label present in the scene.
    ideal_depth : (H, W) float32 noise-free depth (metres), or None.
    scene : the scene description the frame was rendered from (plain data), or None.
    camera_pose : (4, 4) true camera-to-world pose (the frame's own pose may be odometry).
    """

    labels: np.ndarray
    objects: list[ObjectTruth] = field(default_factory=list)
    ideal_depth: np.ndarray | None = None
    scene: dict[str, Any] | None = None
    camera_pose: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.labels = _as(self.labels, np.uint32, "labels")
        _check(self.labels.ndim in (1, 2), f"labels must be (H, W) or (N,); got "
                                           f"{self.labels.shape}")

    tap_suffix: ClassVar[str] = ".npz"

    def save_tap(self, path: str | Path) -> None:
        """Write as NPZ: labels, ideal depth, and the objects (without their meshes) and
        scene as JSON text."""
        import json
        arrays = {"labels": self.labels,
                  "objects": np.array(json.dumps([o.as_dict() for o in self.objects])),
                  "scene": np.array(json.dumps(self.scene))}
        if self.ideal_depth is not None:
            arrays["ideal_depth"] = self.ideal_depth
        if self.camera_pose is not None:
            arrays["camera_pose"] = np.asarray(self.camera_pose, np.float64)
        _save_npz(path, arrays)

    @classmethod
    def load_tap(cls, path: str | Path) -> GroundTruth:
        import json
        with np.load(path, allow_pickle=False) as z:
            objects = [ObjectTruth(o["label"], o["model"], o["category"],
                                   np.array(o["pose"]), None,
                                   o["visible_fraction"] if o["visible_fraction"] is not None
                                   else float("nan"), o["pixels"])
                       for o in json.loads(str(z["objects"]))]
            return cls(z["labels"], objects,
                       z.get("ideal_depth", None),
                       json.loads(str(z["scene"])),
                       z.get("camera_pose", None))

    def __graphkit_preview__(self) -> dict[str, Any]:
        """The true labels as an image and the objects as text, for the HTML report."""
        from graphkit.preview import image_preview, text_preview
        objects = [o.as_dict() for o in self.objects]
        return {"kind": "group", "items": [
            {"title": "true labels", **image_preview(self.labels, "labels")},
            {"title": "objects", **text_preview(objects)}]}

    def object(self, label: int) -> ObjectTruth:
        for o in self.objects:
            if o.label == label:
                return o
        raise KeyError(f"no object with label {label}")


def _save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    from graphkit.atomic import atomic_open
    with atomic_open(path, "wb") as handle:
        np.savez_compressed(handle, **arrays)
