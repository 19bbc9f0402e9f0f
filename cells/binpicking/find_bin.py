"""Finding a rectangular bin in a depth image: its floor plane and its four walls, at any
yaw and camera tilt, so a recording with no camera pose can still be cropped to the bin.

The floor is the largest plane facing the camera (RANSAC on points with normals). What
stands on it, seen from above, is the walls' rims and the parts: the rims' long straight
edges give the bin's yaw (the gradient directions of that occupancy image, taken
four-fold, then sharpened by projection profiles), their fullest slices the walls'
height, and across each axis, of the points near that height, the outermost dense
slices are the rims, whose inner edge is the wall's inner face (a camera looking down sees the faces themselves at a
grazing angle, where a Kinect returns little). The bin frame has its origin on the floor
under the interior's centre, x along the longer interior side, z up.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from pydantic import Field

from cells.features.organized_normals import organized_normals
from cells.geometry.plane import plane_basis, ransac_plane
from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params


@dataclass(eq=False)
class BinBox:
    """A bin's interior: ``pose`` (4, 4) bin → camera (origin on the floor at the
    interior's centre, x along its longer side, z up), ``size`` (3,) interior length,
    width and wall height, metres."""

    pose: np.ndarray
    size: np.ndarray

    def __repr__(self) -> str:
        return f"BinBox({' × '.join(f'{s:.3f}' for s in self.size)} m)"


def find_bin(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator,
             max_tilt: float = 60.0, floor_threshold: float = 0.008,
             min_wall_height: float = 0.02, cell: float = 0.004,
             min_rim_cover: float = 0.6) -> BinBox | None:
    """The bin among points (N, 3) with unit normals (N, 3), camera frame (NaN rows are
    skipped), or None when no floor or not four walls are seen. ``max_tilt``
    (degrees): largest angle between the floor's normal and the camera's axis; each
    wall's rim must run along at least ``min_rim_cover`` of its length."""
    ok = np.isfinite(points).all(axis=1) & np.isfinite(normals).all(axis=1)
    points, normals = points[ok].astype(np.float64), normals[ok].astype(np.float64)
    if len(points) < 100:
        return None
    found = ransac_plane(points, np.array([0.0, 0.0, -1.0]), max_tilt, floor_threshold,
                         300, rng, point_normals=normals)
    if found is None:
        return None
    up, offset = found
    height = points @ up + offset
    high = (height > min_wall_height) & (height < 1.0)
    if high.sum() < 50:
        return None
    e = plane_basis(up)
    q = points[high] @ e.T  # (K, 2) in-plane coordinates of what stands on the floor
    yaw = _sharpest_profiles(q, _edge_direction(q, cell), cell / 2)
    c, s = np.cos(yaw), np.sin(yaw)
    axes = np.array([[c, s], [-s, c]])  # rows: the walls' two directions, in-plane
    q = q @ axes.T
    top = _wall_top(q, height[high], cell / 2)
    rims = np.abs(height[high] - (top - 0.01)) < 0.015  # the walls' top 2.5 cm
    if rims.sum() < 50:
        return None
    faces = []
    for axis in (0, 1):
        inner = _inner_faces(q[rims, axis], cell / 2)
        if inner is None:
            return None
        faces.append(inner)
    (u0, u1), (v0, v1) = faces
    if min(_rim_cover(q[rims], faces, cell)) < min_rim_cover:
        return None  # not four walls around it: objects standing on a floor
    size = np.array([u1 - u0, v1 - v0])
    centre = np.array([(u0 + u1) / 2, (v0 + v1) / 2])
    x, y = axes @ e  # the walls' directions in the camera frame (x × y = up)
    if size[1] > size[0]:  # x along the longer side, the frame kept right-handed
        x, y, size, centre = y, -x, size[::-1], np.array([centre[1], -centre[0]])
    origin = centre[0] * x + centre[1] * y - offset * up
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, up, origin
    return BinBox(pose, np.array([size[0], size[1], top]))


def _rim_cover(q: np.ndarray, faces: list[tuple[float, float]], cell: float,
               depth: float = 0.025) -> list[float]:
    """Per wall (low u, high u, low v, high v), the share of its length (``cell`` slots)
    that holds rim points (in-plane (K, 2), bin axes) within ``depth`` outside its inner
    face: a bin's rim runs all along each wall, what stands on a floor does not."""
    out = []
    for axis in (0, 1):
        other = 1 - axis
        lo, hi = faces[other]
        along = np.arange(lo, hi, 2 * cell)
        for face, outward in ((faces[axis][0], -1.0), (faces[axis][1], 1.0)):
            beyond = (q[:, axis] - face) * outward
            band = (beyond > -0.003) & (beyond < depth) & (q[:, other] >= lo) & \
                (q[:, other] < hi)
            slots = np.unique(np.floor((q[band, other] - lo) / (2 * cell)))
            out.append(len(slots) / max(len(along), 1))
    return out


def _wall_top(q: np.ndarray, height: np.ndarray, cell: float) -> float:
    """The walls' height (m): along each axis the fullest ``cell`` slices of what stands
    on the floor (in-plane points (K, 2), their heights (K,)) are a wall's rim and faces,
    whose highest points (90th percentile) are its top; the median over both axes."""
    tops = []
    for axis in (0, 1):
        slot = np.floor((q[:, axis] - q[:, axis].min()) / cell).astype(np.int64)
        counts = np.bincount(slot)
        fullest = np.argsort(counts)[-3:]
        tops.append(np.percentile(height[np.isin(slot, fullest)], 90))
    return float(np.median(tops))


def _edge_direction(q: np.ndarray, cell: float) -> float:
    """The direction θ in [0, π/2) of the long straight edges of what stands on the
    floor (in-plane points (K, 2), m): the four-fold histogram peak (1° bins) of the
    gradient directions of their occupancy image (``cell`` m pixels), weighted by the
    gradient's size, refined by the circular mean near it. A bin's rims are straight and
    long; parts' edges point every way."""
    from scipy import ndimage
    ij = np.floor((q - q.min(axis=0)) / cell).astype(np.int64)
    image = np.zeros(ij.max(axis=0) + 1, np.float32)
    image[ij[:, 0], ij[:, 1]] = 1.0
    image = ndimage.gaussian_filter(image, 1.0)
    gx, gy = ndimage.sobel(image, 0), ndimage.sobel(image, 1)
    weight = np.hypot(gx, gy).ravel()
    four = np.mod(4 * np.arctan2(gy, gx).ravel(), 2 * np.pi)
    hist, edges = np.histogram(four, bins=360, range=(0, 2 * np.pi), weights=weight)
    hist = ndimage.uniform_filter1d(hist, 5, mode="wrap")
    peak = edges[np.argmax(hist)] + np.pi / 360
    near = np.abs(np.angle(np.exp(1j * (four - peak)))) < np.radians(20)
    mean = np.angle((weight[near] * np.exp(1j * four[near])).sum())
    return float(np.mod(mean, 2 * np.pi) / 4)


def _sharpest_profiles(q: np.ndarray, yaw: float, bin_width: float,
                       search: float = np.radians(6), step: float = np.radians(0.25)
                       ) -> float:
    """The yaw near ``yaw`` (radians) at which the profiles of in-plane points (K, 2)
    along both axes are sharpest (largest sum of squared ``bin_width`` histogram
    counts): straight rims fall into the fewest slices when the axes run along them
    (projection-profile alignment, as document deskewing does)."""
    best, best_score = yaw, -1.0
    for a in np.arange(yaw - search, yaw + search + step / 2, step):
        c, s = np.cos(a), np.sin(a)
        score = 0.0
        for direction in ((c, s), (-s, c)):
            t = q @ np.array(direction)
            counts = np.bincount(np.floor((t - t.min()) / bin_width).astype(np.int64))
            score += float(counts.astype(np.float64) @ counts)
        if score > best_score:
            best, best_score = a, score
    return float(np.mod(best, np.pi / 2))


def _inner_faces(values: np.ndarray, cell: float, reach: float = 0.03,
                 dense: float = 2.0) -> tuple[float, float] | None:
    """The inner faces (low, high) of the two walls across one axis, from the
    coordinates (K,) of what stands on the floor, in ``cell`` slices. A slice is full
    when it holds ``dense`` times the interior's (the middle half's median slice) and a
    tenth of the fullest. From each end, the first full slice is the wall's outside, and
    the innermost full one within ``reach`` of it its inner face: a wall seen from above
    is its rim and, tilted, its inner or outer face, each a dense line; the parts beside
    it are as sparse as the interior."""
    lo = float(values.min())
    counts = np.bincount(np.floor((values - lo) / cell).astype(np.int64))
    if len(counts) * cell < 4 * reach:
        return None
    level = float(np.median(counts[len(counts) // 4: 3 * len(counts) // 4]))
    full = counts >= max(dense * level, 0.1 * counts.max())
    if not full.any():
        return None
    span = round(reach / cell)
    ends = []
    for order in (full, full[::-1]):
        first = int(np.argmax(order))
        window = np.flatnonzero(order[first:first + span + 1])
        ends.append(first + int(window[-1]) + 1)  # slices from this end to the face
    low, high = lo + ends[0] * cell, lo + (len(counts) - ends[1]) * cell
    return (low, high) if high > low else None


class FindBin(Cell):
    """The bin in the depth image (floor and four walls): without a camera pose (a
    recording, a live device) its frame becomes the world, so CropBox and RemovePlane
    work as with a known pose. Outputs the frame posed in the bin's frame and the box
    of its interior (less ``margin``); with a known pose (``find: without_pose``) the
    frame passes as it is and no box is output (CropBox keeps its given box)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), metres (its normals, or "
                    "normals from the image when it has none)"),
              Input("frame", RGBDFrame | None, "the depth frame (None: passed on)"))
    outputs = (Output("frame", RGBDFrame | None, "the frame; posed camera → bin frame "
                      "when the bin was found"),
               Output("box", dict, "{'min', 'max'}: the interior less the margin, in the "
                      "bin frame (for CropBox); absent when not found or not sought"),
               Output("bin", BinBox, "the bin found: pose bin → camera and interior size; "
                      "absent when not found or not sought"))

    class Params(Params):
        find: Literal["without_pose", "always"] = Field(
            "without_pose", description="'without_pose': only for a frame with no camera "
            "pose; 'always': also replace a known pose by the bin's frame.")
        margin: float = Field(0.005, ge=0, description="Kept in from the walls, m: their "
                              "faces out, so voting pairs part with part.")
        below: float = Field(0.05, ge=0, description="Box reaches this far below the "
                             "floor, m.")
        above: float = Field(0.3, gt=0, description="Box reaches this far above the "
                             "floor, m.")
        max_tilt: float = Field(60.0, gt=0, lt=90, description="Largest angle between "
                                "the floor's normal and the camera's axis, degrees.")
        stride: int = Field(2, ge=1, le=8, description="Every n-th row and column are "
                            "searched.")

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        p = self.params
        if frame is None or (p.find == "without_pose" and frame.pose is not None):
            return {"frame": frame}
        if not cloud.organized:
            self.warn("needs an organized cloud: bin not sought")
            return {"frame": frame}
        s = p.stride
        points = cloud.points[::s, ::s]
        normals = (organized_normals(points, 1, 1) if cloud.normals is None
                   else cloud.normals[::s, ::s])
        points, normals = points.reshape(-1, 3), normals.reshape(-1, 3)
        box = find_bin(points, normals, np.random.default_rng(frame.index), p.max_tilt)
        if box is None:
            self.warn("no bin found (a floor and four walls): frame left as it was")
            return {"frame": frame}
        half = box.size[:2] / 2 - p.margin
        return {"frame": replace(frame, pose=np.linalg.inv(box.pose)),
                "box": {"min": [-half[0], -half[1], -p.below],
                        "max": [half[0], half[1], p.above]},
                "bin": box}
