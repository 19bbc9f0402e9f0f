"""Fast plane segmentation of an organized (range) image.

The method of Holz, Holzer, Rusu & Behnke, "Real-Time Plane Segmentation using RGB-D
Cameras", RoboCup Symposium 2011:

1. tangent vectors from neighbouring pixels (along rows and columns), Gaussian-smoothed
   with missing pixels left out (normalized convolution); the normal is their cross
   product, turned towards the camera;
2. normals clustered by binning on the unit sphere (a cube grid over its components);
   bins are taken largest first and merged into a cluster when their mean normal lies
   within ``merge_angle`` of the cluster's mean;
3. within each normal cluster, parallel planes are separated by their offset
   ``d = n·p`` (a 1D histogram, runs of occupied bins);
4. each (normal, offset) cluster is split into connected regions on the pixel grid and
   refitted by least squares.

Everything is a few vectorized passes over the image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy  # scipy.ndimage loads on first use, not at graph load

from cells.features.organized_normals import finite_points


@dataclass(eq=False)
class PlaneSegment:
    """One planar region: ``normal·p + offset = 0`` (unit normal towards the camera).

    pixels : flat indices into the cloud's leading shape. rms : fit residual, metres.
    """

    normal: np.ndarray
    offset: float
    pixels: np.ndarray
    rms: float

    @property
    def size(self) -> int:
        return len(self.pixels)


@dataclass(eq=False)
class PlaneSegments:
    """Planar regions of one cloud.

    labels : int32 of the cloud's leading shape, 0 none, k ≥ 1 for ``planes[k-1]``.
    planes : largest first.
    """

    labels: np.ndarray
    planes: list[PlaneSegment] = field(default_factory=list)

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import image_preview
        if self.labels.ndim == 2:
            return {"title": f"{len(self.planes)} planes",
                    **image_preview(self.labels, "labels")}
        return {"kind": "text", "text": f"{len(self.planes)} planes"}


def range_image_normals(points: np.ndarray, step: int = 1, sigma: float = 1.5,
                        max_depth_change: float = 0.03) -> np.ndarray:
    """(H, W, 3) float32 unit normals of an organized cloud (NaN where undefined).

    Tangents are differences ``step`` pixels apart along rows and columns; a difference
    across a depth jump above ``max_depth_change``·z is left out (zero). The tangent fields
    are Gaussian-smoothed (``sigma`` pixels) before their cross product is taken; the
    smoothing is not renormalized by the number of valid neighbours, as scaling a tangent
    does not change the direction of the cross product.
    """
    p = np.asarray(points, np.float32)
    h, w, _ = p.shape
    out = np.full((h, w, 3), np.nan, np.float32)
    s = step
    if h <= 2 * s or w <= 2 * s:
        return out
    z = p[..., 2]
    limit = np.float32(max_depth_change * 2 * s) * z
    tangents = []
    for axis in (1, 0):
        t = np.zeros_like(p)
        if axis == 1:
            t[:, s:-s] = p[:, 2 * s:] - p[:, :-2 * s]
        else:
            t[s:-s] = p[2 * s:] - p[:-2 * s]
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(t[..., 2]) <= limit[...])
        t[bad] = 0.0
        if sigma > 0:
            t = np.stack([scipy.ndimage.gaussian_filter(t[..., c], sigma, mode="constant",
                                                  truncate=2.5) for c in range(3)], -1)
        tangents.append(t)
    (ax, ay, az), (bx, by, bz) = (np.moveaxis(t, -1, 0) for t in tangents)
    nx, ny, nz = by * az - bz * ay, bz * ax - bx * az, bx * ay - by * ax  # ty × tx
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        sign = np.where(nx * p[..., 0] + ny * p[..., 1] + nz * p[..., 2] > 0,
                        np.float32(-1), np.float32(1)) / norm
    sign[~finite_points(p) | (norm < 1e-12)] = np.nan
    out[..., 0], out[..., 1], out[..., 2] = nx * sign, ny * sign, nz * sign
    return out


def _normal_clusters(normals: np.ndarray, bin_size: float, min_bin: int,
                     merge_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Cluster id per normal (−1: none) and (K, 3) cluster mean normals."""
    keys = np.floor((normals + 1.0) / bin_size).astype(np.int64)
    side = int(np.ceil(2.0 / bin_size)) + 1
    flat = (keys[:, 0] * side + keys[:, 1]) * side + keys[:, 2]
    uniq, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack([np.bincount(inverse, normals[:, i], len(uniq)) for i in range(3)], 1)
    cos_merge = np.cos(merge_angle)
    cluster_of_bin = np.full(len(uniq), -1, np.int64)
    means: list[np.ndarray] = []
    totals: list[np.ndarray] = []
    for b in np.argsort(-counts):
        if counts[b] < min_bin:
            break
        mean = sums[b] / np.linalg.norm(sums[b])
        for k, m in enumerate(means):
            if mean @ m > cos_merge:
                cluster_of_bin[b] = k
                totals[k] = totals[k] + sums[b]
                means[k] = totals[k] / np.linalg.norm(totals[k])
                break
        else:
            cluster_of_bin[b] = len(means)
            means.append(mean)
            totals.append(sums[b].copy())
    return cluster_of_bin[inverse], np.array(means).reshape(-1, 3)


def _offset_runs(d: np.ndarray, tolerance: float, min_bin: int) -> np.ndarray:
    """Run id per offset value (−1: in a sparse bin): runs of well-filled histogram bins."""
    lo = d.min()
    idx = np.floor((d - lo) / tolerance).astype(np.int64)
    counts = np.bincount(idx)
    full = counts >= min_bin
    run = np.cumsum(np.diff(np.concatenate([[False], full])).clip(0))  # new run at each start
    run_of_bin = np.where(full, run - 1, -1)
    return run_of_bin[idx]


def segment_planes(points: np.ndarray, normals: np.ndarray, bin_size: float = 0.1,
                   merge_angle_deg: float = 12.0, offset_tolerance: float = 0.02,
                   fit_tolerance: float = 0.02, min_pixels: int = 100) -> PlaneSegments:
    """Planar regions of an organized cloud (H, W, 3) with normals (H, W, 3), metres.

    bin_size : cube-grid cell on the normal components. merge_angle_deg : bins whose mean
    normals differ less are one normal cluster. offset_tolerance : histogram bin of plane
    offsets, metres. fit_tolerance : a pixel farther than this from its region's refitted
    plane leaves it. min_pixels : smallest region kept.
    """
    shape = points.shape[:-1]
    labels = np.zeros(shape, np.int32)
    pts = points.reshape(-1, 3)
    nrm = normals.reshape(-1, 3)
    ok = np.flatnonzero(finite_points(pts) & finite_points(nrm))
    if len(ok) < min_pixels:
        return PlaneSegments(labels)
    cluster, means = _normal_clusters(nrm[ok], bin_size, max(3, min_pixels // 10),
                                      np.deg2rad(merge_angle_deg))
    region = np.full(len(ok), -1, np.int64)
    next_id = 0
    for k in range(len(means)):
        members = np.flatnonzero(cluster == k)
        if len(members) < min_pixels:
            continue
        d = pts[ok[members]] @ means[k]
        runs = _offset_runs(d, offset_tolerance, max(3, min_pixels // 20))
        keep = runs >= 0
        region[members[keep]] = runs[keep] + next_id
        next_id += int(runs.max()) + 1 if keep.any() else 0
    # Connected regions on the pixel grid: label (region id + 1) images component-wise.
    grid = np.zeros(int(np.prod(shape)), np.int64)
    grid[ok] = region + 1
    grid = grid.reshape(shape)
    segments: list[PlaneSegment] = []
    comp_flat = np.zeros(grid.size, np.int64)
    if len(shape) == 2:  # each region alone, inside its bounding box
        n = 0
        comp = comp_flat.reshape(shape)
        for rid, box in enumerate(scipy.ndimage.find_objects(grid), start=1):
            if box is None:
                continue
            inside = grid[box] == rid
            parts, count = scipy.ndimage.label(inside, structure=np.ones((3, 3), bool))
            comp[box][inside] = parts[inside] + n
            n += count
    else:
        comp_flat, n = grid.reshape(-1), int(grid.max())
    sizes = np.bincount(comp_flat, minlength=n + 1)
    for c in np.argsort(-sizes):
        if c == 0 or sizes[c] < min_pixels:
            continue
        pix = np.flatnonzero(comp_flat == c)
        q = pts[pix].astype(np.float64)
        centre = q.mean(axis=0)
        _, vecs = np.linalg.eigh((q - centre).T @ (q - centre))
        normal = vecs[:, 0]
        if normal @ centre > 0:
            normal = -normal
        offset = float(-normal @ centre)
        dist = np.abs(q @ normal + offset)
        pix = pix[dist < fit_tolerance]
        if len(pix) < min_pixels:
            continue
        segments.append(PlaneSegment(normal, offset, pix,
                                     float(np.sqrt(np.mean(dist[dist < fit_tolerance] ** 2)))))
    segments.sort(key=lambda s: -s.size)
    for i, s in enumerate(segments):
        labels.reshape(-1)[s.pixels] = i + 1
    return PlaneSegments(labels, segments)
