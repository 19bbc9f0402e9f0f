"""Silhouette cues of a posed model against the depth image, pixel by pixel.

The verification counts of ``verify.score_hypothesis`` are over model points: how many
the scene explains, how many the sensor saw through. They cannot tell a right pose of a
flat part from a wrong one lying on a larger face of another part: both explain their
points. The image can. A part really there ends where its outline is, so just outside
its rendered silhouette the sensor sees something farther (what it lies on) or nothing;
a part wrongly posed on another's face has that face going on across its outline.
This is the depth-discontinuity evidence that Drost & Ilic ("3D Object Detection and
Localization using Multimodal Point Pair Features", 3DIMPVT 2012) match as edges, used
here to verify rather than to vote; the inside-silhouette shares are Aldoma et al.'s
(ECCV 2012) cues at pixel resolution.

The model's camera-facing points are z-buffered into the pixels (the nearest wins), the
silhouette is closed over the gaps between samples, and each closed pixel takes the depth
of its nearest rendered one. The outline ring is the ``ring`` pixels around it.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from cells.types import Intrinsics

CUES = ("silhouette pixels", "pixels explained", "pixels seen through", "pixels hidden",
        "pixels without depth", "outline pixels", "outline at a jump", "outline continued",
        "outline nearer", "explained residual (m)")


def silhouette_cues(points: np.ndarray, normals: np.ndarray, pose: np.ndarray,
                    depth: np.ndarray, intrinsics: Intrinsics, inlier: float = 0.005,
                    jump: float = 0.01, ring: int = 2) -> np.ndarray:
    """(len(CUES),) cues of model points (M, 3) and normals (M, 3), posed by ``pose``
    (4, 4) model → camera, against ``depth`` (rows, cols) metres:

    - the silhouette's pixel count and the shares of it whose measured depth is within
      ``inlier`` of the model's (explained), farther (seen through), nearer (hidden by
      something in front) or missing;
    - the outline ring's pixel count and the shares of it where the measured depth is
      farther than the model's edge by more than ``jump`` or missing (the part ends
      there), within ``jump`` (a surface goes on past the outline), or nearer;
    - the mean |measured − model| depth of the explained pixels.

    Only the part of the silhouette inside the image counts. All zeros when fewer than 5
    camera-facing model points project into the image."""
    r, t = pose[:3, :3], pose[:3, 3]
    p = points @ r.T + t
    facing = np.einsum("ij,ij->i", normals @ r.T, -p) > 0
    p = p[facing & (p[:, 2] > 1e-3)]
    with np.errstate(over="ignore", invalid="ignore"):
        u = np.round(intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx)
        v = np.round(intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy)
    in_view = (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
    if in_view.sum() < 5:
        return np.zeros(len(CUES))
    p, u, v = p[in_view], u[in_view].astype(np.int64), v[in_view].astype(np.int64)
    margin = 2 * ring
    u0, v0 = u.min() - margin, v.min() - margin
    shape = (v.max() - v0 + margin + 1, u.max() - u0 + margin + 1)
    zbuf = np.full(shape, np.inf)
    np.minimum.at(zbuf, (v - v0, u - u0), p[:, 2])
    rendered = np.isfinite(zbuf)
    silhouette = ndimage.binary_closing(rendered, iterations=2)
    nearest = ndimage.distance_transform_edt(~rendered, return_distances=False,
                                             return_indices=True)
    model_z = zbuf[nearest[0], nearest[1]]
    rows, cols = np.mgrid[v0:v0 + shape[0], u0:u0 + shape[1]]
    in_image = (rows >= 0) & (rows < depth.shape[0]) & (cols >= 0) & (cols < depth.shape[1])
    seen = np.full(shape, np.nan)
    seen[in_image] = depth[rows[in_image], cols[in_image]]
    outline = ndimage.binary_dilation(silhouette, iterations=ring) & ~silhouette
    with np.errstate(invalid="ignore"):
        dz = seen - model_z
        missing = np.isnan(seen)
        explained = silhouette & (np.abs(dz) < inlier)
        n_in, n_out = max(int(silhouette.sum()), 1), max(int(outline.sum()), 1)
        return np.array([
            silhouette.sum(), explained.sum() / n_in,
            (silhouette & (dz > inlier)).sum() / n_in,
            (silhouette & (dz < -inlier)).sum() / n_in,
            (silhouette & missing).sum() / n_in,
            outline.sum(), (outline & ((dz > jump) | missing)).sum() / n_out,
            (outline & (np.abs(dz) <= jump)).sum() / n_out,
            (outline & (dz < -jump)).sum() / n_out,
            float(np.abs(dz[explained]).mean()) if explained.any() else inlier])
