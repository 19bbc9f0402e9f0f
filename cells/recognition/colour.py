"""Colour as evidence for bin picking: parts of one kind look alike in one bin.

The models carry no colour (CAD meshes, or scans under other light), but the scene does,
and in a bin the parts of one model share their material while those of another most
often differ. Two uses follow, both on *chromaticity* — r, g, b over r + g + b, which
shading (a face turned from the light) leaves unchanged:

- **pair gating** (``ppf.vote``): a scene pair whose two points differ in colour spans two
  objects, so it only adds noise to the voting — as the colour point-pair features of
  Choi & Christensen ("3D Pose Estimation of Daily Objects Using an RGB-D Camera",
  IROS 2012) would say, here without the model's colour;
- **scene consistency** (``consistency_features``): a hypothesis whose colour matches the
  confident detections of its own model, and not those of the other models, is more
  likely right. Telling ``peg_block`` from ``step`` — boxes of nearly one size whose peg
  or stair is often hidden — is where the geometry alone fails.

Pixels too dark for a reliable chromaticity (r + g + b below ``DARK`` of 765) are NaN:
unknown, so they pair with anything and count for nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cells.types import PointCloud

DARK = 60.0
CONSISTENCY = ("first-stage probability", "colour distance to own model",
               "probability of own model's reference", "colour distance to other models",
               "other minus own distance")


def chromaticity(colors: np.ndarray) -> np.ndarray:
    """(N, 3) chromaticity of 8-bit colours (N, 3); NaN rows where the pixel is dark."""
    c = np.asarray(colors, np.float64).reshape(-1, 3)
    total = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = c / total
    out[total[:, 0] < DARK] = np.nan
    return out


def scene_chromaticity(cloud: PointCloud) -> np.ndarray | None:
    """(N, 3) chromaticity of the points ``features.local_cells.scene_arrays`` keeps
    (finite point and normal), or None when the cloud has no colours."""
    if cloud.colors is None or cloud.normals is None:
        return None
    pts = cloud.points.reshape(-1, 3)
    nrm = cloud.normals.reshape(-1, 3)
    ok = np.isfinite(pts).all(axis=1) & np.isfinite(nrm).all(axis=1)
    return chromaticity(cloud.colors.reshape(-1, 3)[ok])


def region_colour(chroma: np.ndarray, index: np.ndarray | None) -> np.ndarray:
    """(3,) median chromaticity of the scene points ``index`` (NaN if none is known)."""
    if index is None or not len(index):
        return np.full(3, np.nan)
    c = chroma[index]
    c = c[np.isfinite(c).all(axis=1)]
    return np.median(c, axis=0) if len(c) else np.full(3, np.nan)


def consistency_features(models: Sequence[str], colours: np.ndarray,
                         explained: Sequence[np.ndarray | None], first: np.ndarray,
                         reference: float = 0.5, max_shared: float = 0.1) -> np.ndarray:
    """(N, len(CONSISTENCY)) features of N hypotheses of one scene against each other.

    ``models`` (N,) names, ``colours`` (N, 3) their ``region_colour``, ``explained`` their
    scene points, ``first`` (N,) first-stage probabilities. The *references* of a
    hypothesis are the others with a probability of at least ``reference`` that share at
    most ``max_shared`` of their points with it (another object, not a rival pose of the
    same one). Features: its own probability; the L1 colour distance to the most probable
    reference of its model, and that reference's probability; the least distance to a
    reference of another model; the second distance minus the first. NaN where there is
    no such reference or no colour."""
    n = len(models)
    out = np.full((n, len(CONSISTENCY)), np.nan)
    out[:, 0] = first
    if n == 0:
        return out
    names = np.asarray(models)
    sets = [np.asarray(e if e is not None else [], np.int64) for e in explained]
    sizes = np.array([len(s) for s in sets])
    confident = np.flatnonzero((first >= reference) & (sizes > 0)
                               & np.isfinite(colours).all(axis=1))
    for i in range(n):
        if not sizes[i] or not np.isfinite(colours[i]).all():
            continue
        refs = [j for j in confident if j != i and
                len(np.intersect1d(sets[i], sets[j], assume_unique=True))
                <= max_shared * min(sizes[i], sizes[j])]
        if not refs:
            continue
        refs = np.array(refs)
        dist = np.abs(colours[refs] - colours[i]).sum(axis=1)
        own = names[refs] == names[i]
        if own.any():
            best = np.argmax(np.where(own, first[refs], -np.inf))
            out[i, 1], out[i, 2] = dist[best], first[refs[best]]
        if (~own).any():
            out[i, 3] = dist[~own].min()
        out[i, 4] = out[i, 3] - out[i, 1]
    return out
