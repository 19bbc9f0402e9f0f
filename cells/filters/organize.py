"""Unorganized clouds made organized, so the organized (image) cells run on them.

A depth camera's cloud saved without its image structure (the missing points dropped,
the rest in any order: PCL's ``removeNaNFromPointCloud``, a shuffled or filtered copy) is
still a pinhole back-projection: each point's x/z is (u − cx)/fx and y/z is (v − cy)/fy
for its pixel (u, v), so the normalized coordinates of the points fall on two lattices
whose spacings are 1/fx and 1/fy. ``fit_lattice`` finds them; ``organize`` scatters the
points back into their image (NaN elsewhere) and keeps, per input point, its pixel, so
labels computed on the image come back one per input point, in input order
(``CloudLayout.per_point``). A cloud that is no single camera's image (fused from several
views, resampled) has no such lattice: it is projected into a virtual camera at its
origin instead, the nearest point winning each pixel, and the points that lose a pixel
take that pixel's label when they lie within ``SHARED_DEPTH`` of its point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cells.types import Intrinsics, PointCloud, RGBDFrame
from graphkit import Cell, Input, Output

SPLIT = 1e-5  # normalized-coordinate gap that separates two lattice lines (float32 noise ~1e-7)
TOLERANCE = 0.02  # a lattice line within this share of a spacing of its integer
MIN_ON_LATTICE = 0.995  # share of the points that must lie on the lattice
VIRTUAL_FOCAL = 580.0  # px: the Kinect v1's, for a cloud that is no camera's image
VIRTUAL_SIZE = (480, 640)  # rows, cols of that virtual camera
SHARED_DEPTH = 0.01  # m: a point behind another on one pixel takes its label within this
MAX_SIDE = 4096  # px: a fitted image larger than this is no camera's (a quantized cloud)


@dataclass(frozen=True)
class CloudLayout:
    """Where the points of an unorganized input cloud sit in the organized image made
    of them: ``pixel`` (N,) the flat pixel of input point n (−1: not finite, or behind
    another point by more than ``SHARED_DEPTH``), ``shape`` (rows, cols), the camera,
    whether the camera was fitted from the points (``fitted``) or is the virtual one, and
    whether every finite point has a pixel of its own (``exact``: a back-projection)."""

    pixel: np.ndarray
    shape: tuple[int, int]
    intrinsics: Intrinsics
    exact: bool
    fitted: bool = True  # the camera fitted from the points (else the virtual one)

    def per_point(self, image: np.ndarray, fill: int = 0) -> np.ndarray:
        """(N,) the values of ``image`` (rows, cols) at each input point's pixel, in input
        order; ``fill`` for points that have none."""
        flat = np.asarray(image).reshape(-1)
        out = np.full(len(self.pixel), fill, flat.dtype)
        has = self.pixel >= 0
        out[has] = flat[self.pixel[has]]
        return out


def fit_lattice(t: np.ndarray) -> tuple[float, float, np.ndarray] | None:
    """(spacing, origin, index) with t ≈ origin + spacing · index for the normalized
    coordinates t (N,) of a back-projection (x/z or y/z), index (N,) int64 from 0; None
    when the values fall on no lattice (fewer than two lines, or more than
    1 − ``MIN_ON_LATTICE`` of the points off it)."""
    order = np.argsort(t, kind="stable")
    ts = t[order]
    new_line = np.diff(ts) > SPLIT
    line = np.concatenate([[0], np.cumsum(new_line)])
    n_lines = int(line[-1]) + 1
    if n_lines < 2:
        return None
    centre = np.bincount(line, ts) / np.bincount(line)
    gaps = np.diff(centre)
    smallest = gaps.min()
    step = float(np.median(gaps[gaps < 1.5 * smallest]))
    k = (centre - centre[0]) / step
    index = np.round(k)
    weight = np.bincount(line)
    on = np.abs(k - index) < TOLERANCE
    if weight[on].sum() < MIN_ON_LATTICE * len(t):
        return None
    # least squares over the lines on the lattice, each weighed by its points
    a, b = np.polyfit(index[on], centre[on], 1, w=np.sqrt(weight[on]))
    per_point = np.empty(len(t), np.int64)
    per_point[order] = np.round((ts - b) / a).astype(np.int64)
    return float(a), float(b), per_point - per_point.min()


def organize(cloud: PointCloud) -> tuple[PointCloud, CloudLayout] | None:
    """The organized cloud (rows, cols, 3) of an unorganized ``cloud`` and where each
    input point went, or None when no camera fits it (no finite point in front of the
    origin, or fewer than 3 of them)."""
    pts = cloud.points.astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)
    idx = np.flatnonzero(ok)
    if len(idx) < 3:
        return None
    p = pts[idx]
    fit_u, fit_v = fit_lattice(p[:, 0] / p[:, 2]), fit_lattice(p[:, 1] / p[:, 2])
    fitted = (fit_u is not None and fit_v is not None and
              max(fit_u[2].max(), fit_v[2].max()) < MAX_SIDE)
    if fitted:
        (au, bu, u), (av, bv, v) = fit_u, fit_v
        (u, cx, cols), (v, cy, rows) = _centred(u, -bu / au), _centred(v, -bv / av)
        fitted = max(rows, cols) <= MAX_SIDE
    if fitted:
        shape = (rows, cols)
        intr = Intrinsics(cols, rows, 1 / au, 1 / av, cx, cy)
        flat = v * cols + u
        exact = len(np.unique(flat)) == len(flat)
    else:
        rows, cols = VIRTUAL_SIZE
        f = VIRTUAL_FOCAL
        tu, tv = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        cx = (cols - 1) / 2 - f * (tu.min() + tu.max()) / 2
        cy = (rows - 1) / 2 - f * (tv.min() + tv.max()) / 2
        intr = Intrinsics(cols, rows, f, f, cx, cy)
        u = np.clip(np.round(f * tu + cx), 0, cols - 1).astype(np.int64)
        v = np.clip(np.round(f * tv + cy), 0, rows - 1).astype(np.int64)
        shape, flat, exact = (rows, cols), v * cols + u, False
    # the nearest point wins a pixel; the others share it when close behind
    nearest_first = np.lexsort((p[:, 2], flat))
    first = np.ones(len(flat), bool)
    first[1:] = flat[nearest_first][1:] != flat[nearest_first][:-1]
    winner = np.empty(len(flat), np.int64)
    winner[nearest_first] = nearest_first[np.maximum.accumulate(
        np.where(first, np.arange(len(flat)), 0))]
    keep = p[:, 2] - p[winner, 2] <= SHARED_DEPTH
    image = np.full(shape + (3,), np.nan, np.float32)
    wins = winner == np.arange(len(flat))
    image.reshape(-1, 3)[flat[wins]] = cloud.points[idx[wins]]
    colors = None
    if cloud.colors is not None:
        colors = np.zeros(shape + (3,), np.uint8)
        colors.reshape(-1, 3)[flat[wins]] = cloud.colors[idx[wins]]
    pixel = np.full(len(pts), -1, np.int64)
    pixel[idx[keep]] = flat[keep]
    return (PointCloud(image, colors),
            CloudLayout(pixel, shape, intr, bool(exact), bool(fitted)))


def _centred(index: np.ndarray, centre: float) -> tuple[np.ndarray, float, int]:
    """Pixel indices (from 0) moved into the smallest image centred on the principal
    point ``centre`` (in the same indices), as a camera's image is: (indices, principal
    point, size). The pixels then have the sensor's parity, for the cells that take
    every other pixel."""
    top = int(index.max())
    offset = max(int(np.ceil(top - 2 * centre - 1e-6)), 0)
    size = max(round(2 * (centre + offset)) + 1, top + offset + 1)
    return index + offset, centre + offset, size


def frame_of(organized: PointCloud, intrinsics: Intrinsics) -> RGBDFrame:
    """The depth frame (and colour, when the cloud has it) of an organized cloud."""
    return RGBDFrame(organized.points[..., 2].copy(), intrinsics, organized.colors)


class OrganizeCloud(Cell):
    """An organized cloud for the organized cells, whatever the source gives: an
    organized cloud passes through (with its frame); an unorganized one is scattered
    into its camera's image when it is one (``fit_lattice``), else projected into a
    virtual camera (one warning), with a depth frame of the fitted camera and its
    layout, so ``RestoreLayout`` can give labels back per input point. A cloud with no
    point in front of the camera (none finite, or fewer than 3) gets a warning and an
    empty image."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3) or unorganized (N, 3)"),
              Input("frame", RGBDFrame | None, "the source's depth frame, if any",
                    default=None))
    outputs = (Output("cloud", PointCloud, "organized (H, W, 3)"),
               Output("frame", RGBDFrame | None, "the source's frame, or the depth of the "
                      "organized cloud under the fitted camera"),
               Output("layout", CloudLayout | None, "where each input point went (None: "
                      "the input was organized)"))

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        if cloud.organized:
            return {"cloud": cloud, "frame": frame, "layout": None}
        made = organize(cloud)
        if made is None:
            self.warn(f"an unorganized cloud of {len(cloud)} point(s) with fewer than 3 "
                      f"finite ones in front of the camera: no camera fits it; empty labels")
            empty = PointCloud(np.full((1, 1, 3), np.nan, np.float32))
            layout = CloudLayout(np.full(len(cloud), -1, np.int64), (1, 1),
                                 Intrinsics.kinect_v1(), False)
            return {"cloud": empty, "frame": None, "layout": layout}
        organized, layout = made
        if not layout.fitted:
            self.warn("an unorganized cloud that is no single camera's image (its points "
                      "fall on no pixel lattice): projected into a virtual Kinect camera "
                      "at its origin; points hidden there take their pixel's label")
        elif not layout.exact:
            self.warn("an unorganized cloud with several points on some pixels of its "
                      "camera (frames fused?): points behind another take its label")
        pose = frame.pose if frame is not None else None
        depth = frame_of(organized, layout.intrinsics)
        if pose is not None:
            depth = RGBDFrame(depth.depth, depth.intrinsics, depth.color, pose,
                              frame.timestamp, frame.index)
        return {"cloud": organized, "frame": depth, "layout": layout}


class RestoreLayout(Cell):
    """Labels of an organized image given back in the input's layout: one per input
    point, in input order, for an unorganized input (``OrganizeCloud``'s layout; 0 for
    points with no pixel); as they are for an organized one. With the cloud to write
    them with: the input cloud, or the organized one processed."""

    inputs = (Input("labels", np.ndarray, "(H, W) labels of the organized image"),
              Input("cloud", PointCloud, "the organized cloud the labels are of"),
              Input("original", PointCloud, "the source's cloud"),
              Input("layout", CloudLayout | None, "OrganizeCloud's layout"))
    outputs = (Output("labels", np.ndarray, "labels of the source cloud's leading shape"),
               Output("cloud", PointCloud, "the cloud the labels are of"))

    def process(self, labels: np.ndarray, cloud: PointCloud, original: PointCloud,
                layout: CloudLayout | None) -> dict[str, Any]:
        if layout is None:
            return {"labels": labels, "cloud": cloud}
        if labels.shape != layout.shape:
            raise ValueError(f"labels of shape {labels.shape} for an image of "
                             f"{layout.shape}")
        return {"labels": layout.per_point(labels), "cloud": original}
