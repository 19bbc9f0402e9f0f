"""True boundary classes of a simulated frame, from its noise-free render.

The ground truth that ``tools/eval_occlusion.py`` scores the boundary classifier against
and that the learned classifier (``cells/occlusion/learned.py``) is trained on: every
object boundary pixel (an object pixel with a 4-neighbour outside the object, in the
measured labels) gets its class from what the noise-free render shows beyond it.
"""

from __future__ import annotations

import numpy as np

from cells.geometry.image import shift
from cells.occlusion.codes import (
    CONTOUR,
    DIRECTIONS,
    MISSING,
    NONE,
    OCCLUDED,
    PRIORITY,
)


def true_classes(labels: np.ndarray, ideal_labels: np.ndarray, ideal_depth: np.ndarray,
                 continues: int = 3) -> np.ndarray:
    """(H, W) uint8 true boundary classes of the objects (labels ≥ 2) of a simulated frame;
    labels: measured (0 where depth is NaN); ideal_*: the noise-free render.

    Along each direction out of the object, the noise-free render says what is really
    there: the object going on for ``continues`` pixels or more → missing (its data was
    lost); the object ending first (a lost silhouette pixel) or nothing of it → what comes
    after it decides: a nearer object → occluded, anything else → true contour."""
    h, w = labels.shape
    out = np.zeros((h, w), np.uint8)
    inside = labels >= 2
    lab = labels.astype(np.int64)
    ideal = ideal_labels.astype(np.int64)
    for dy, dx in DIRECTIONS:
        q_lab = shift(lab, dy, dx, -1)
        edge = inside & (q_lab != lab) & (q_lab >= 0)
        run = np.ones((h, w), bool)  # the object still there at q, q + d, …
        after = np.full((h, w), -1, np.int64)
        after_depth = np.full((h, w), np.nan, np.float32)
        for k in range(1, continues + 1):
            ik = shift(ideal, k * dy, k * dx, -1)
            dk = shift(ideal_depth, k * dy, k * dx, np.nan)
            ends = run & (ik != lab)
            after = np.where(ends, ik, after)
            after_depth = np.where(ends, dk, after_depth)
            run &= ik == lab
        cls = np.full((h, w), CONTOUR, np.uint8)
        cls[run] = MISSING
        with np.errstate(invalid="ignore"):
            cls[~run & (after >= 2) & (after != lab) & (after_depth < ideal_depth)] = \
                OCCLUDED
        cls[~edge] = NONE
        out = np.where(PRIORITY[cls] > PRIORITY[out], cls, out)
    return out


def border_mask(shape: tuple[int, int]) -> np.ndarray:
    """bool (H, W): the image's outermost pixels (no neighbour on one side)."""
    m = np.zeros(shape, bool)
    m[0], m[-1], m[:, 0], m[:, -1] = True, True, True, True
    return m
