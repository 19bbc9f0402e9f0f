"""Segmentation cells: support plane, prism extraction, clustering, label handling.

Labels follow PCL and mOSD everywhere: an integer image (or vector) of the cloud's leading
shape, 0 nothing, 1 the supporting plane, 2.. objects (largest first).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.filters.basic import with_mask
from cells.geometry.image import dilate
from cells.geometry.plane import Plane, inside_hull, plane_hull, ransac_plane
from cells.segmentation.organized import (
    concave_creases,
    depth_breaks,
    depth_jump_map,
    label_segments,
    regrow_labels,
)
from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params

LABELS_DOC = "uint32 of the cloud's leading shape: 0 none, 1 plane, 2.. objects"


def up_vector(frame: RGBDFrame | None, default: list[float]) -> tuple[np.ndarray, bool]:
    """World "up" in the camera frame from the frame's pose; else ``default``. The flag
    says whether the pose was known."""
    if frame is not None and frame.pose is not None:
        return frame.pose[:3, :3].T @ np.array([0.0, 0.0, 1.0]), True
    up = np.asarray(default, np.float64)
    return up / np.linalg.norm(up), False


class SupportPlane(Cell):
    """The operating surface: the largest RANSAC plane whose normal is near "up".

    "Up" comes from the frame's camera pose when known (normal within ``max_angle``,
    default ±5°, and the surface ``surface_height`` above the world's z = 0, so the floor
    is not taken for a table); without a pose, ``default_up`` (camera −y: the image's up)
    is used with the wider ``fallback_angle``.
    """

    inputs = (Input("cloud", PointCloud, "organized or unorganized, metres; normals used "
                    "when present"),
              Input("frame", RGBDFrame | None, "its camera pose gives 'up'", default=None))
    outputs = (Output("plane", Plane | None, "normal, offset, inlier mask, hull; None when "
                      "no plane"),)

    class Params(Params):
        threshold: float = Field(0.012, gt=0, description="Inlier distance, metres.")
        iterations: int = Field(100, ge=1, description="RANSAC hypotheses.")
        max_angle: float = Field(5.0, gt=0, le=90, description="Max normal-to-up angle "
                                 "when the camera pose is known, degrees.")
        fallback_angle: float = Field(60.0, gt=0, le=90, description="The same without a "
                                      "pose, around default_up, degrees.")
        default_up: list[float] = Field([0.0, -1.0, 0.0], description="'Up' in the camera "
                                        "frame when the pose is unknown.")
        normal_agreement: float = Field(0.8, ge=0, le=1, description="Min cos between a "
                                        "point's normal and the plane's, for plane points.")
        seed: int = Field(0, ge=0, description="RANSAC random seed (runs are repeatable).")
        min_inliers: int = Field(200, ge=3, description="Fewer inliers: no plane.")
        surface_height: list[float] = Field([0.2, 1.6], min_length=2, max_length=2,
                                            description="World heights (m) the operating "
                                            "surface may have, when the pose is known.")

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        p = self.params
        up, known = up_vector(frame, p.default_up)
        valid = cloud.valid_mask()
        offsets = None
        if known:  # offset = camera height above the plane
            cam_h = float(frame.pose[2, 3])
            offsets = (cam_h - p.surface_height[1], cam_h - p.surface_height[0])
        pick = np.flatnonzero(valid.reshape(-1))[::3]
        normals = None if cloud.normals is None else cloud.normals.reshape(-1, 3)[pick]
        found = ransac_plane(cloud.points.reshape(-1, 3)[pick], up, p.max_angle if known
                             else p.fallback_angle, p.threshold, p.iterations,
                             np.random.default_rng(p.seed), offset_range=offsets,
                             point_normals=normals)
        if found is None:
            self.warn("no support plane found")
            return {"plane": None}
        normal, offset = found
        normal = normal.astype(np.float32)
        with np.errstate(invalid="ignore"):
            inliers = valid & (np.abs(cloud.points @ normal + np.float32(offset)) < p.threshold)
            if cloud.normals is not None:
                inliers &= ~(cloud.normals @ normal < p.normal_agreement)
        if inliers.sum() < p.min_inliers:
            self.warn(f"no support plane found (best has {int(inliers.sum())} inliers, "
                      f"fewer than {p.min_inliers})")
            return {"plane": None}
        idx = np.flatnonzero(inliers)  # an even thinning to ~3000 points keeps the outline
        hull = plane_hull(cloud.points.reshape(-1, 3)[idx[::max(1, len(idx) // 3000)]],
                          normal, offset)
        return {"plane": Plane(normal, offset, inliers, hull)}


class RemovePlane(Cell):
    """Remove the dominant plane (RANSAC) and everything behind it: the bin floor, a
    table or the ground under the parts. With the camera pose known, the plane must be
    horizontal within ``max_angle``."""

    inputs = (Input("cloud", PointCloud, "organized or unorganized, m"),
              Input("frame", RGBDFrame | None, "for the camera pose (gravity)", default=None))
    outputs = (Output("cloud", PointCloud, "the points more than 'threshold' in front of "
                      "the plane (organized clouds keep their shape, removed points NaN)"),)

    class Params(Params):
        threshold: float = Field(0.012, gt=0, description="Plane inlier distance, m.")
        max_angle: float = Field(10.0, gt=0, le=90, description="Largest tilt from "
                                 "horizontal when the pose is known, degrees.")
        iterations: int = Field(300, ge=10, description="RANSAC hypotheses.")
        seed: int = Field(0, description="RANSAC seed (runs are repeatable).")

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        pts = cloud.points.reshape(-1, 3)
        valid = np.isfinite(pts).all(axis=1)
        up, known = up_vector(frame, [0.0, 0.0, 1.0])
        found = ransac_plane(pts[valid], up if known else None,
                             self.params.max_angle if known else 90.0, self.params.threshold,
                             self.params.iterations, np.random.default_rng(self.params.seed))
        if found is None:
            self.warn("no plane found: nothing removed")
            return {"cloud": cloud}
        normal, offset = found
        height = np.full(len(pts), -np.inf)
        height[valid] = pts[valid] @ normal + offset
        keep = height > self.params.threshold
        return {"cloud": with_mask(cloud, keep.reshape(cloud.shape))}


class PrismExtraction(Cell):
    """Points above the plane, between ``min_height`` and ``max_height``, whose projection
    lies inside the plane's convex hull (PCL's ExtractPolygonalPrismData)."""

    inputs = (Input("cloud", PointCloud, "the cloud the plane was found in, metres"),
              Input("plane", Plane | None, "support plane"))
    outputs = (Output("mask", np.ndarray, "bool of the cloud's leading shape: object "
                      "candidates"),)

    class Params(Params):
        min_height: float = Field(0.006, ge=0, description="Metres above the plane.")
        max_height: float = Field(0.5, gt=0, description="Metres above the plane.")

    def process(self, cloud: PointCloud, plane: Plane | None) -> dict[str, Any]:
        if plane is None:
            return {"mask": np.zeros(cloud.shape, bool)}
        with np.errstate(invalid="ignore"):
            h = plane.height(cloud.points)
            mask = (h > self.params.min_height) & (h < self.params.max_height) & ~plane.inliers
        idx = np.flatnonzero(mask)
        inside = inside_hull(cloud.points.reshape(-1, 3)[idx], plane.normal, plane.hull)
        mask.reshape(-1)[idx[~inside]] = False
        return {"mask": mask}


def _compose(plane: Plane | None, objects: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    labels = np.zeros(shape, np.uint32)
    if plane is not None:
        labels[plane.inliers] = 1
    labels[objects > 0] = objects[objects > 0].astype(np.uint32) + 1
    return labels


class OrganizedObjectSegmentation(Cell):
    """Split object candidates of an organized cloud into objects on the pixel grid: cut at
    depth discontinuities and concave creases, then connected components."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3) with normals"),
              Input("mask", np.ndarray, "bool (H, W) object candidates"),
              Input("plane", Plane | None, "support plane (its inliers get label 1)"))
    outputs = (Output("labels", np.ndarray, LABELS_DOC),)

    class Params(Params):
        curvature: float = Field(20.0, gt=0, description="Concave curvature (1/m) that "
                                 "separates two surfaces.")
        crease_step: int = Field(2, ge=1, description="Pixel distance of the curvature "
                                 "test.")
        jump_depth: float = Field(0.0, ge=0, description="Depth (m) at which depth_jump "
                                  "holds; beyond it the step grows with depth², as the "
                                  "Kinect's depth noise does (0: depth_jump·z "
                                  "everywhere).")
        depth_jump: float = Field(0.02, gt=0, description="Relative depth step that "
                                  "separates surfaces.")
        max_jump: float = Field(0.0, ge=0, description="The separating step grows with "
                                "depth up to this share of the depth (0: no bound).")
        min_size: int = Field(60, ge=1, description="Smallest object, pixels.")
        size_depth: float = Field(0.0, ge=0, description="Beyond this depth (m) the "
                                  "smallest object shrinks with the square of depth: the "
                                  "same area on the object (0: min_size everywhere).")
        regrow: int = Field(2, ge=0, description="Cut pixels rejoin a segment this close "
                            "(pixels) on the same surface.")
        slope_ratio: float = Field(0.0, ge=0, description="A depth step is a break only "
                                   "when also this many times the steps beside it (0: "
                                   "any step over depth_jump; a steep smooth surface "
                                   "changes depth evenly, an occluding edge once).")
        cut_dilation: int = Field(1, ge=0, description="Widen cuts by this many pixels "
                                  "(closes one-pixel leaks between objects).")
        foot: float = Field(0.012, ge=0, description="Objects grow down into the band "
                            "this far above the plane (metres) that the prism leaves out, "
                            "over pixels whose normal is not the plane's (0: off).")

    def process(self, cloud: PointCloud, mask: np.ndarray, plane: Plane | None
                ) -> dict[str, Any]:
        if not cloud.organized or cloud.normals is None:
            self.warn("needs an organized cloud with normals (OrganizedNormals before it): "
                      "no objects")
            return {"labels": _compose(plane, np.zeros(cloud.shape, np.int32), cloud.shape)}
        p = self.params
        objects = np.zeros(cloud.shape, np.int32)
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        if len(rows):
            # Work on the candidates' bounding box: every stencil (breaks, creases,
            # dilation, feet) reaches at most ``margin`` pixels past it (regrowing stays
            # on the candidates), so the labels are those of the whole image, at a
            # fraction of the cost.
            margin = 2 * p.crease_step + p.cut_dilation + FOOT_STEPS + 4
            box = (slice(max(rows[0] - margin, 0), rows[-1] + margin + 1),
                   slice(max(cols[0] - margin, 0), cols[-1] + margin + 1))
            crop = PointCloud(cloud.points[box], None if cloud.colors is None
                              else cloud.colors[box], cloud.normals[box])
            objects[box] = self._segment(crop, mask[box], plane)
        if plane is not None and not objects.any():
            self.warn("no objects on the support plane")
        return {"labels": _compose(plane, objects, cloud.shape)}

    def _segment(self, cloud: PointCloud, mask: np.ndarray, plane: Plane | None
                 ) -> np.ndarray:
        p = self.params
        jump = depth_jump_map(cloud.points[..., 2], p.depth_jump, p.jump_depth, p.max_jump)
        cut = depth_breaks(cloud.points, jump, p.slope_ratio) | concave_creases(
            cloud.points, cloud.normals, p.crease_step, p.curvature)
        if p.cut_dilation:
            cut = dilate(cut, p.cut_dilation)
        objects = label_segments(mask, cut, cloud.points, p.min_size, p.regrow, jump,
                                 p.size_depth)
        if plane is not None and p.foot > 0:
            objects = grow_feet(objects, cloud, plane, p.foot, jump)
        return objects


FOOT_STEPS = 4
"""Pixels an object grows down into the band beside the plane (grow_feet)."""


def grow_feet(objects: np.ndarray, cloud: PointCloud, plane: Plane, foot: float,
              jump: float | np.ndarray, steps: int = FOOT_STEPS) -> np.ndarray:
    """Give each object the bottom band of its sides that lies too close to the plane for
    the prism (under ``foot`` metres high): pixels there whose normal is tilted away from
    the plane's (|n·up| < 0.7, not table) join a 4-neighbouring object at a depth within
    ``jump`` × depth, ``steps`` times. Returns new (H, W) object labels."""
    with np.errstate(invalid="ignore"):
        h = plane.height(cloud.points)
        tilt = np.abs(cloud.normals @ plane.normal.astype(np.float32))
        band = (h > -foot) & (h < foot) & (tilt < 0.7)
    return regrow_labels(objects, band | (objects > 0), cloud.points[..., 2], steps, jump)


class EuclideanClustering(Cell):
    """Clusters of object candidates closer than ``tolerance`` (KD-tree; PCL's
    EuclideanClusterExtraction), optionally with the tolerance growing with range."""

    inputs = (Input("cloud", PointCloud, "organized or unorganized, metres"),
              Input("mask", np.ndarray, "bool object candidates of the leading shape"),
              Input("plane", Plane | None, "support plane (its inliers get label 1)",
                    default=None))
    outputs = (Output("labels", np.ndarray, LABELS_DOC),)

    class Params(Params):
        tolerance: float = Field(0.02, gt=0, description="Link distance, metres (at 1 m "
                                 "when range_scaled).")
        range_scaled: bool = Field(False, description="Scale the tolerance with depth.")
        min_size: int = Field(50, ge=1, description="Smallest cluster, points.")
        max_size: int = Field(1_000_000, ge=1, description="Largest cluster, points.")

    def process(self, cloud: PointCloud, mask: np.ndarray, plane: Plane | None
                ) -> dict[str, Any]:
        from cells.segmentation.clusters import euclidean_components
        p = self.params
        idx = np.flatnonzero(mask.reshape(-1) & cloud.valid_mask().reshape(-1))
        objects = np.zeros(len(cloud), np.int64)
        if len(idx):
            pts = cloud.points.reshape(-1, 3)[idx]
            radius = p.tolerance * (float(np.median(pts[:, 2])) if p.range_scaled else 1.0)
            comp = euclidean_components(pts, radius)
            sizes = np.bincount(comp)
            order = np.argsort(-sizes)
            rank = np.zeros(len(sizes), np.int64)
            good = order[(sizes[order] >= p.min_size) & (sizes[order] <= p.max_size)]
            rank[good] = np.arange(1, len(good) + 1)
            objects[idx] = rank[comp]
        return {"labels": _compose(plane, objects.reshape(cloud.shape), cloud.shape)}


class UpsampleLabels(Cell):
    """Labels computed on a down-sampled organized cloud, spread back to full resolution.

    The coarse pixel (i, j) is the full-resolution pixel (s·i, s·j) (OrganizedDownsample).
    Every full-resolution pixel takes the label of whichever of its (up to four)
    surrounding coarse samples is nearest in depth — a depth-guided (joint bilateral)
    upsampling, so object borders follow the full-resolution depth edges instead of
    s × s blocks. NaN pixels get 0."""

    inputs = (Input("labels", np.ndarray, "coarse (h, w) labels"),
              Input("cloud", PointCloud, "the full-resolution organized cloud"))
    outputs = (Output("labels", np.ndarray, "(H, W) " + LABELS_DOC),)

    def process(self, labels: np.ndarray, cloud: PointCloud) -> dict[str, Any]:
        if labels.shape == cloud.shape:
            return {"labels": labels.astype(np.uint32, copy=False)}
        if not cloud.organized or labels.ndim != 2 or 0 in labels.shape:
            self.warn(f"labels of shape {labels.shape} do not fit a cloud of shape "
                      f"{cloud.shape}: all 0")
            return {"labels": np.zeros(cloud.shape, np.uint32)}
        return {"labels": depth_guided_upsample(labels.astype(np.uint32, copy=False),
                                                cloud.points[..., 2])}


def depth_guided_upsample(labels: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(H, W) labels from coarse (h, w) ``labels`` sampled at every s-th pixel of the
    full-resolution depth ``z`` (metres, NaN invalid): each pixel takes the label of the
    surrounding coarse sample nearest in depth; 0 where z is NaN. Only pixels whose
    surrounding samples disagree, one of them an object, need the depth test (object
    borders)."""
    h, w = z.shape
    ch, cw = labels.shape
    sy, sx = -(-h // ch), -(-w // cw)
    full = np.broadcast_to(labels[:, None, :, None], (ch, sy, cw, sx)).reshape(
        ch * sy, cw * sx)[:h, :w]
    full = np.ascontiguousarray(full)
    # coarse cells whose right, lower or diagonal neighbour has another label, one of
    # them an object's (the plane's ragged inlier border is left as sampled)
    obj = labels >= 2
    right = np.zeros((ch, cw), bool)
    right[:, :-1] = (labels[:, :-1] != labels[:, 1:]) & (obj[:, :-1] | obj[:, 1:])
    down = np.zeros((ch, cw), bool)
    down[:-1] = (labels[:-1] != labels[1:]) & (obj[:-1] | obj[1:])
    diag = np.zeros((ch, cw), bool)
    diag[:-1, :-1] = (labels[:-1, :-1] != labels[1:, 1:]) & (obj[:-1, :-1] | obj[1:, 1:])
    ci, cj = np.nonzero(right | down | diag)
    if len(ci):
        zc = z[:ch * sy:sy, :cw * sx:sx]
        zc = np.where(np.isfinite(zc), zc, np.inf)
        # full-resolution pixels of those cells, off the sample itself
        dy, dx = np.meshgrid(np.arange(sy), np.arange(sx), indexing="ij")
        rr = (ci[:, None] * sy + dy.ravel()[None, :]).ravel()
        cc = (cj[:, None] * sx + dx.ravel()[None, :]).ravel()
        keep = (rr < h) & (cc < w)
        rr, cc = rr[keep], cc[keep]
        zp = z[rr, cc]
        r0, c0 = rr // sy, cc // sx
        r1 = np.minimum(r0 + (rr % sy > 0), ch - 1)
        c1 = np.minimum(c0 + (cc % sx > 0), cw - 1)
        best = labels[r0, c0]
        best_d = np.abs(zc[r0, c0] - zp)
        for ri, cj2 in ((r0, c1), (r1, c0), (r1, c1)):
            d = np.abs(zc[ri, cj2] - zp)
            closer = d < best_d
            best = np.where(closer, labels[ri, cj2], best)
            best_d = np.where(closer, d, best_d)
        full[rr, cc] = best
    full[~np.isfinite(z)] = 0
    return full


class AttachLabels(Cell):
    """The cloud with a label field, for writing (e.g. organized PCD with labels)."""

    inputs = (Input("cloud", PointCloud, "any cloud"),
              Input("labels", np.ndarray, "labels of the cloud's leading shape"))
    outputs = (Output("cloud", PointCloud, "the same arrays plus labels"),)

    def process(self, cloud: PointCloud, labels: np.ndarray) -> dict[str, Any]:
        if labels.shape != cloud.shape:
            raise ValueError(f"labels have shape {labels.shape}, the cloud {cloud.shape}")
        return {"cloud": PointCloud(cloud.points, cloud.colors, cloud.normals, labels)}
