"""Surface normals of an organized cloud from its image neighbours (no KD-tree).

Tangents are central differences ``step`` pixels apart along rows and columns; their cross
product is the normal, oriented towards the camera. Differences across a depth jump larger
than ``max_depth_change``·z are rejected (as PCL's integral-image normals do), and the
normal field is then averaged over a (2·smooth+1)² window ignoring invalid pixels.
Cost: a few vectorized passes over the image.
Reference: Holzer et al., "Adaptive Neighborhood Selection for Real-Time Surface Normal
Estimation from Organized Point Cloud Data Using Integral Images", IROS 2012.
"""

from __future__ import annotations

import numpy as np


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
    # coordinate planes: every pass below runs over contiguous (H, W) memory
    x, y, z = (np.ascontiguousarray(p[..., i]) for i in range(3))
    rows, cols = slice(s, h - s), slice(s, w - s)
    ax, ay, az = (a[rows, 2 * s:] - a[rows, :-2 * s] for a in (x, y, z))  # along rows
    bx, by, bz = (a[2 * s:, cols] - a[:-2 * s, cols] for a in (x, y, z))  # along columns
    zc = z[rows, cols]
    limit = np.float32(max_depth_change * 2 * s) * zc
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        bad = (np.abs(az) > limit) | (np.abs(bz) > limit)
        nx = by * az - bz * ay  # n = dy × dx
        ny = bz * ax - bx * az
        nz = bx * ay - by * ax
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        norm[bad] = np.nan
        facing = nx * x[rows, cols] + ny * y[rows, cols] + nz * zc
        scale = np.where(facing > 0, np.float32(-1), np.float32(1)) / norm
        comps = [nx * scale, ny * scale, nz * scale]
        if smooth > 0:  # the direction of a window's summed unit normals is their mean's
            comps = [box_sum(np.nan_to_num(c, nan=0.0, copy=False), smooth) for c in comps]
            inv = 1.0 / np.sqrt(comps[0] ** 2 + comps[1] ** 2 + comps[2] ** 2)
        else:
            inv = np.ones_like(zc)
        inv[~np.isfinite(x[rows, cols] + y[rows, cols] + zc)] = np.nan  # no point
        for i, c in enumerate(comps):
            np.multiply(c, inv, out=out[rows, cols, i])
    return out


def box_sum(a: np.ndarray, radius: int) -> np.ndarray:
    """Sum of a float (H, W) array over (2·radius + 1)² windows, zero outside; same
    shape. Shifted adds, separable (faster than scipy's uniform_filter at small radii)."""
    rows = a.copy()
    for k in range(1, radius + 1):
        rows[k:] += a[:-k]
        rows[:-k] += a[k:]
    out = rows.copy()
    for k in range(1, radius + 1):
        out[:, k:] += rows[:, :-k]
        out[:, :-k] += rows[:, k:]
    return out
