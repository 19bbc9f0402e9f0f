"""Surface normals of an organized cloud from its image neighbours (no KD-tree).

Tangents are central differences ``step`` pixels apart along rows and columns; their cross
product is the normal, oriented towards the camera. Differences across a depth jump larger
than ``max_depth_change``·z are rejected (as PCL's integral-image normals do), and the
normal field is then averaged over a (2·smooth+1)² window ignoring invalid pixels.
Cost: a few vectorized passes over the image, about 10 ms at 640×480.
Reference: Holzer et al., "Adaptive Neighborhood Selection for Real-Time Surface Normal
Estimation from Organized Point Cloud Data Using Integral Images", IROS 2012.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter


def finite_points(points: np.ndarray) -> np.ndarray:
    """bool of the leading shape: all three coordinates finite (fast: no axis reduction)."""
    return np.isfinite(points[..., 0] + points[..., 1] + points[..., 2])


def organized_normals(points: np.ndarray, step: int = 2, smooth: int = 2,
                      max_depth_change: float = 0.02) -> np.ndarray:
    """(H, W, 3) float32 unit normals (NaN where undefined) of an organized cloud.

    points : (H, W, 3) float32 metres, NaN where missing. step : tangent half-width in
    pixels. smooth : averaging radius in pixels (0: none). max_depth_change : relative
    depth change beyond which two pixels are not on one surface.
    """
    p = np.asarray(points, np.float32)
    h, w, _ = p.shape
    s = step
    out = np.full((h, w, 3), np.nan, np.float32)
    if h <= 2 * s or w <= 2 * s:
        return out
    inner = (slice(s, h - s), slice(s, w - s))
    dx = p[s:h - s, 2 * s:] - p[s:h - s, :-2 * s]  # (h-2s, w-2s, 3)
    dy = p[2 * s:, s:w - s] - p[:-2 * s, s:w - s]
    z = p[inner][..., 2]
    limit = np.float32(max_depth_change * 2 * s) * z
    with np.errstate(invalid="ignore"):
        bad = (np.abs(dx[..., 2]) > limit) | (np.abs(dy[..., 2]) > limit)
    ax, ay, az = dx[..., 0], dx[..., 1], dx[..., 2]
    bx, by, bz = dy[..., 0], dy[..., 1], dy[..., 2]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        nx = by * az - bz * ay  # n = dy × dx
        ny = bz * ax - bx * az
        nz = bx * ay - by * ax
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        norm[bad] = np.nan
        pc = p[inner]
        sign = np.where(nx * pc[..., 0] + ny * pc[..., 1] + nz * pc[..., 2] > 0,
                        np.float32(-1), np.float32(1))  # face the camera at the origin
        scale = sign / norm
    comps = [nx * scale, ny * scale, nz * scale]
    if smooth > 0:  # the direction of a window's summed unit normals is their mean's
        size = 2 * smooth + 1
        comps = [uniform_filter(np.nan_to_num(c, nan=0.0), size, mode="constant")
                 for c in comps]
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = 1.0 / np.sqrt(comps[0] ** 2 + comps[1] ** 2 + comps[2] ** 2)
            comps = [c * inv for c in comps]
    for i, c in enumerate(comps):
        out[inner + (i,)] = c
    out[~finite_points(p)] = np.nan
    return out
