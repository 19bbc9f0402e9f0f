"""Furniture parts: planar regions and Euclidean clusters of what structure removal left.

Large non-structure plane regions (a chair's back, a box's side, a table top seen from
above) are parts as they are. The remaining points are classed by the shape of their
neighbourhood in the image — a vertical stick (a leg), a horizontal strip (a table top or
seat seen edge-on) or a blob — by the eigenvectors of the local covariance, and each class
is split into Euclidean clusters (KD-tree), the smallest kept a number of points that
falls with depth² beyond ``size_depth`` (the same area on the furniture). Every part is
then described against gravity:
PCA of its horizontal spread, bottom and top heights above the floor, and the best of a
plane, cylinder or box fit with its fit quality.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field

from cells.office.structure import Structure
from cells.segmentation.clusters import euclidean_clusters
from cells.segmentation.range_planes import PlaneSegments
from graphkit import Params

KINDS = ("vertical_plane", "horizontal_plane", "vertical_stick", "horizontal_strip", "blob")
SMALLEST = 5  # points: no part is smaller, however far


@dataclass(eq=False)
class FurniturePart:
    """One part, in world coordinates (z up, floor at 0), metres.

    pixels : flat indices into the cloud. kind : one of ``KINDS``. length ≥ width : the
    horizontal extents (PCA of x, y). bottom, top : 2nd/98th height percentiles.
    primitive : best of plane / cylinder / box; fit : its share of points within 1 cm.
    range : distance from the sensor to its centroid (0: unknown).
    """

    id: int
    kind: str
    pixels: np.ndarray
    centroid: np.ndarray
    length: float
    width: float
    bottom: float
    top: float
    primitive: str
    fit: float
    points: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 3)))
    range: float = 0.0

    @property
    def height(self) -> float:
        """Vertical extent, metres."""
        return self.top - self.bottom

    def attributes(self) -> dict[str, Any]:
        """The attributes patterns test (plain numbers and strings)."""
        return {"kind": self.kind, "length": self.length, "width": self.width,
                "bottom": self.bottom, "top": self.top, "height": self.height,
                "primitive": self.primitive, "fit": self.fit, "size": len(self.pixels),
                "range": self.range}

    def as_dict(self) -> dict[str, Any]:
        return {"id": self.id, **{k: (round(v, 4) if isinstance(v, float) else v)
                                  for k, v in self.attributes().items()},
                "centroid": np.round(self.centroid, 4).tolist()}


@dataclass(eq=False)
class PartSet:
    """The parts of one frame; ``labels`` (leading shape, int32): 0 none, k = part k−1."""

    parts: list[FurniturePart]
    labels: np.ndarray
    to_world: np.ndarray

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import image_preview
        if self.labels.ndim == 2:
            return {"title": f"{len(self.parts)} parts",
                    **image_preview(self.labels.astype(np.uint32), "labels")}
        return {"kind": "text", "text": f"{len(self.parts)} parts"}


def voxel_centres(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """(M, 3) centroids of the occupied ``voxel``-sized cells and the cell of each point."""
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse = np.unique(flat, return_inverse=True)
    inverse = inverse.reshape(-1)
    m = int(inverse.max()) + 1
    sums = np.stack([np.bincount(inverse, points[:, i], m) for i in range(3)], axis=1)
    return sums / np.bincount(inverse, minlength=m)[:, None], inverse


def local_classes(points: np.ndarray, radius: float, linearity: float,
                  max_tilt_deg: float, smoothing: int = 2) -> np.ndarray:
    """Class per point (N, 3), world frame: 0 vertical stick, 1 horizontal strip, 2 blob;
    from the eigenvectors of the covariance of the points within ``radius``."""
    from scipy.sparse import identity
    n = len(points)
    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    adj = coo_matrix((np.ones(2 * len(pairs)), (np.r_[pairs[:, 0], pairs[:, 1]],
                                                 np.r_[pairs[:, 1], pairs[:, 0]])),
                     shape=(n, n)).tocsr() + identity(n, format="csr")
    count = np.asarray(adj.sum(axis=1)).reshape(-1)
    mean = (adj @ points) / count[:, None]
    cov = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            c = (adj @ (points[:, i] * points[:, j])) / count - mean[:, i] * mean[:, j]
            cov[:, i, j] = cov[:, j, i] = c
    vals, vecs = np.linalg.eigh(cov)
    major = np.abs(vecs[:, 2, 2])  # z component of the largest axis
    linear = vals[:, 2] > linearity * np.maximum(vals[:, 1], 1e-12)
    cls = np.full(n, 2, np.int8)
    cls[linear & (major > np.cos(np.deg2rad(max_tilt_deg)))] = 0
    cls[linear & (major < np.sin(np.deg2rad(max_tilt_deg)))] = 1
    cls[count < 4] = 2
    for _ in range(smoothing):  # majority vote of the neighbourhood
        votes = np.stack([adj @ (cls == c).astype(np.float64) for c in range(3)], axis=1)
        cls = np.argmax(votes, axis=1).astype(np.int8)
    return cls


def shape_kind(part: FurniturePart, narrow: float) -> str:
    """A non-planar part's kind from its whole extent: tall and narrow is a stick, long and
    low a strip, anything else a blob."""
    if part.length <= narrow and part.height >= 2.5 * part.length:
        return "vertical_stick"
    if part.length >= 3.0 * max(part.height, part.width):
        return "horizontal_strip"
    return "blob"


def _linked_groups(members: list[int], linked: Callable[[int, int], bool]
                   ) -> list[list[int]]:
    """Connected groups of ``members`` under the pair test ``linked(a, b)``."""
    group = {i: i for i in members}

    def root(i: int) -> int:
        while group[i] != i:
            i = group[i]
        return i

    for a_i, a in enumerate(members):
        for b in members[a_i + 1:]:
            if root(a) != root(b) and linked(a, b):
                group[root(a)] = root(b)
    out: dict[int, list[int]] = {}
    for i in members:
        out.setdefault(root(i), []).append(i)
    return list(out.values())


def merge_sticks(parts: list[FurniturePart], gap: float, reach: float, narrow: float
                 ) -> list[list[int]]:
    """Groups of narrow non-planar part indices that are pieces of one stick: centres
    within ``reach`` horizontally and vertical gap below ``gap`` (a leg split by
    occlusion or noise)."""
    sticks = [i for i, p in enumerate(parts) if p.kind in ("vertical_stick", "blob")
              and p.length <= narrow]

    def linked(a: int, b: int) -> bool:
        pa, pb = parts[a], parts[b]
        near = np.linalg.norm(pa.centroid[:2] - pb.centroid[:2]) < reach
        return bool(near and max(pa.bottom, pb.bottom) - min(pa.top, pb.top) < gap)

    return _linked_groups(sticks, linked)


def merge_levels(parts: list[FurniturePart], height_tolerance: float, gap: float,
                 flat: float) -> list[list[int]]:
    """Groups of part indices that are pieces of one horizontal board: flat parts
    (horizontal planes and strips, and blobs at most ``flat`` tall) whose mid-heights
    agree within ``height_tolerance`` and whose footprints (bounding boxes) are within
    ``gap`` of each other, metres — a table top cut up by what stands before it, or seen
    edge-on in pieces, is one top."""
    level = [i for i, p in enumerate(parts) if p.kind in ("horizontal_plane",
             "horizontal_strip") or (p.kind == "blob" and p.height <= flat)]
    lo = {i: parts[i].points[:, :2].min(axis=0) for i in level}
    hi = {i: parts[i].points[:, :2].max(axis=0) for i in level}

    def linked(a: int, b: int) -> bool:
        pa, pb = parts[a], parts[b]
        if abs((pa.bottom + pa.top) - (pb.bottom + pb.top)) / 2 > height_tolerance:
            return False
        apart = np.maximum(0, np.maximum(lo[a] - hi[b], lo[b] - hi[a]))
        return bool(np.linalg.norm(apart) <= gap)

    return _linked_groups(level, linked)


def describe_part(pid: int, kind: str, pixels: np.ndarray, world: np.ndarray,
                  fit_tolerance: float = 0.01) -> FurniturePart:
    """Attributes of one part from its world points (N, 3)."""
    xy = world[:, :2] - world[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy) if len(xy) >= 3 else (None, np.eye(2))
    lo, hi = np.percentile(np.column_stack([xy @ vecs, world[:, 2]]), [2, 98], axis=0)
    width, length = (float(v) for v in (hi - lo)[:2])
    bottom, top = float(lo[2]), float(hi[2])
    primitive, fit = best_primitive(world[:: max(1, len(world) // 300)], fit_tolerance)
    return FurniturePart(pid, kind, pixels, world.mean(axis=0), length, width, bottom, top,
                         primitive, fit, world)


def best_primitive(pts: np.ndarray, tol: float) -> tuple[str, float]:
    """The simplest of plane, cylinder (vertical axis) and box that explains the points
    nearly as well as the best, with its share of points within ``tol``."""
    from cells.geometry.fits import fit_circle
    c = pts.mean(axis=0)
    x = pts - c
    _, vecs = np.linalg.eigh(x.T @ x)
    plane_q = float((np.abs(x @ vecs[:, 0]) < tol).mean())
    circle = fit_circle(x[:, :2]) if len(x) >= 3 else None
    cyl_q = 0.0
    if circle is not None and circle[1] < 1.0:
        cyl_q = float((np.abs(np.linalg.norm(x[:, :2] - circle[0], axis=1) - circle[1])
                       < tol).mean())
    ax = vecs.T
    local = x @ ax.T
    lo, hi = np.percentile(local, [2, 98], axis=0)
    half = (hi - lo) / 2
    box_q = float((np.abs(np.abs(local) - half).min(axis=1) < tol).mean())
    scores = {"plane": plane_q, "cylinder": cyl_q, "box": box_q}
    best = max(scores.values())
    name = next(k for k in ("plane", "cylinder", "box") if scores[k] >= best - 0.05)
    return name, scores[name]


def plane_area(points: np.ndarray) -> float:
    """Area (m²) of a planar patch (N, 3): the product of its two in-plane extents."""
    x = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(x.T @ x)
    proj = x @ vecs[:, 1:]
    lo, hi = np.percentile(proj, [2, 98], axis=0)
    ext = hi - lo
    return float(ext[0] * ext[1])


def smallest_part(depths: np.ndarray, min_size: int, size_depth: float) -> int:
    """Points the smallest part at these camera depths (N,) metres has: ``min_size``, or
    beyond ``size_depth`` (> 0) metres, at their median depth z, ``min_size`` ×
    (``size_depth`` / z)² and at least ``SMALLEST``: the same area on the furniture (a far
    chair's legs are a few points each)."""
    if size_depth <= 0 or not len(depths):
        return min_size
    z = float(np.median(depths))
    if z <= size_depth:
        return min_size
    return max(SMALLEST, int(round(min_size * (size_depth / z) ** 2)))


class PartParams(Params):
    """How parts are cut (the module doc says how); ``ExtractParts`` takes them as its
    own params, so their defaults are written once, here."""

    min_plane_area: float = Field(0.04, gt=0, description="A planar region smaller than "
                                  "this (m²) is left to clustering.")
    voxel: float = Field(0.02, gt=0, description="Cell size for the local shape classes, "
                         "metres.")
    radius: float = Field(0.06, gt=0, description="Neighbourhood of the local shape "
                          "classes, metres.")
    linearity: float = Field(3.5, gt=1, description="Largest/second eigenvalue above this: "
                             "a stick or strip.")
    max_tilt_deg: float = Field(25.0, gt=0, lt=90, description="A plane or stick within "
                                "this of horizontal (vertical) counts as one, degrees.")
    tolerance: float = Field(0.035, gt=0, description="Euclidean cluster link distance, "
                             "metres.")
    fringe: int = Field(2, ge=0, description="Pixels of a planar region's ragged border "
                        "given to it when near its plane (0: none).")
    fringe_distance: float = Field(0.025, gt=0, description="How near its plane a fringe "
                                   "pixel must be, metres.")
    level_tolerance: float = Field(0.03, gt=0, description="Flat parts whose heights "
                                   "agree within this are one board when near, metres.")
    level_gap: float = Field(0.15, ge=0, description="Flat parts at one height closer "
                             "than this are one board (a top seen in pieces), metres; "
                             "0: never merged.")
    min_size: int = Field(15, ge=1, description="Smallest part, points.")
    size_depth: float = Field(0.0, ge=0, description="Beyond this depth (metres) the "
                              "smallest part is an area, not min_size points: min_size "
                              "× (size_depth / z)², at least 5 (a part's image shrinks "
                              "with the square of its depth z; 0: min_size everywhere).")
    max_points: int = Field(1000, ge=10, description="Points of a part kept to describe "
                            "it (a seeded sample).")


def extract_parts(points: np.ndarray, planes: PlaneSegments, structure: Structure,
                  params: PartParams | None = None) -> PartSet:
    """The parts of an organized cloud (H, W, 3), camera frame (see module doc)."""
    p = params or PartParams()
    min_plane_area, voxel, radius, linearity = p.min_plane_area, p.voxel, p.radius, \
        p.linearity
    max_tilt_deg, tolerance, fringe, fringe_distance = p.max_tilt_deg, p.tolerance, \
        p.fringe, p.fringe_distance
    min_size, max_points = p.min_size, p.max_points
    shape = points.shape[:-1]
    flat = points.reshape(-1, 3)
    rest = structure.rest.reshape(-1).copy()
    to_world = structure.to_world
    world = np.full_like(flat, np.nan)
    world[rest] = flat[rest] @ to_world[:3, :3].T.astype(np.float32) + \
        to_world[:3, 3].astype(np.float32)
    up = to_world[2, :3]
    labels = np.zeros(len(flat), np.int32)
    parts: list[FurniturePart] = []
    rng = np.random.default_rng(0)

    def add(kind: str, pix: np.ndarray) -> None:
        w = world[pix]
        if len(w) > max_points:
            w = w[rng.choice(len(w), max_points, replace=False)]
        parts.append(describe_part(len(parts), kind, pix, w))

    free = rest.copy()
    for seg in planes.planes:
        pix = seg.pixels[rest[seg.pixels]]
        if len(pix) < min_size:
            continue
        if plane_area(flat[pix]) < min_plane_area:
            continue
        horizontal = abs(float(seg.normal @ up)) > np.cos(np.deg2rad(max_tilt_deg))
        free[pix] = False
        if fringe and len(shape) == 2:  # the plane's ragged border belongs to it
            from cells.geometry.image import dilate
            mask = np.zeros(len(flat), bool)
            mask[pix] = True
            ring = np.flatnonzero(dilate(mask.reshape(shape), fringe).reshape(-1) & free)
            with np.errstate(invalid="ignore"):
                near = np.abs(flat[ring] @ seg.normal.astype(np.float32)
                              + np.float32(seg.offset)) < fringe_distance
            pix = np.concatenate([pix, ring[near]])
            free[ring[near]] = False
        add("horizontal_plane" if horizontal else "vertical_plane", pix)
    idx = np.flatnonzero(free)
    if len(idx) >= (min(min_size, SMALLEST) if p.size_depth > 0 else min_size):
        centres, cell_of = voxel_centres(world[idx], voxel)
        classes = local_classes(centres, radius, linearity, max_tilt_deg)
        for c, kind in enumerate(KINDS[2:]):
            cells = np.flatnonzero(classes == c)
            for members in euclidean_clusters(centres[cells], tolerance, 2):
                keep = np.zeros(len(centres), bool)
                keep[cells[members]] = True
                pix = idx[keep[cell_of]]
                if len(pix) >= smallest_part(flat[pix, 2], min_size, p.size_depth):
                    add(kind, pix)

    def merged(groups: list[list[int]], boards: bool) -> list[FurniturePart]:
        """``parts`` with each group of several made one part: a horizontal plane when
        ``boards`` joins a plane in, else a blob (its kind is found again below)."""
        groups = [g for g in groups if len(g) > 1]
        in_group = {i for g in groups for i in g}
        out = [part for i, part in enumerate(parts) if i not in in_group]
        for g in groups:
            pix = np.concatenate([parts[i].pixels for i in g])
            w = world[pix]
            if len(w) > max_points:
                w = w[rng.choice(len(w), max_points, replace=False)]
            plane = boards and any(parts[i].kind == "horizontal_plane" for i in g)
            out.append(describe_part(0, "horizontal_plane" if plane else "blob", pix, w))
        return out

    parts = merged(merge_sticks(parts, gap=0.025, reach=0.06, narrow=0.15), boards=False)
    if p.level_gap > 0:
        parts = merged(merge_levels(parts, p.level_tolerance, p.level_gap, flat=0.06),
                       boards=True)
    sensor = to_world[:3, 3]
    for i, part in enumerate(parts):
        part.id = i
        part.range = float(np.linalg.norm(part.centroid - sensor))
        if not part.kind.endswith("plane"):
            part.kind = shape_kind(part, 0.15)
        labels[part.pixels] = i + 1
    return PartSet(parts, labels.reshape(shape), to_world)
