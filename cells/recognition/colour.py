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
    from cells.features.local_cells import scene_rows
    if cloud.colors is None or cloud.normals is None:
        return None
    return chromaticity(cloud.colors.reshape(-1, 3)[scene_rows(cloud)])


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
    shared = _shared_points(sets)
    known = np.isfinite(colours).all(axis=1) & (sizes > 0)
    confident = np.flatnonzero((first >= reference) & known)
    for i in np.flatnonzero(known):
        refs = confident[(confident != i) & (shared[i, confident] <= max_shared *
                                             np.minimum(sizes[i], sizes[confident]))]
        if not len(refs):
            continue
        dist = np.abs(colours[refs] - colours[i]).sum(axis=1)
        own = names[refs] == names[i]
        if own.any():
            best = np.argmax(np.where(own, first[refs], -np.inf))
            out[i, 1], out[i, 2] = dist[best], first[refs[best]]
        if (~own).any():
            out[i, 3] = dist[~own].min()
        out[i, 4] = out[i, 3] - out[i, 1]
    return out


def _shared_points(sets: list[np.ndarray]) -> np.ndarray:
    """(N, N) how many scene points each two of N index sets share (one sparse product)."""
    from scipy.sparse import csr_matrix
    rows = np.repeat(np.arange(len(sets)), [len(s) for s in sets])
    cols = np.concatenate(sets) if sets else np.zeros(0, np.int64)
    width = int(cols.max()) + 1 if len(cols) else 1
    incidence = csr_matrix((np.ones(len(cols), np.float32), (rows, cols)),
                           shape=(len(sets), width))
    return (incidence @ incidence.T).toarray()
