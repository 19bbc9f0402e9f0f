"""Morphology and shifts of organized (H, W) images, in numpy: the small neighbourhood
operations the organized cells share (a cross dilation, a shift with a fill)."""

from __future__ import annotations

from typing import Any

import numpy as np


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Grow a bool image by ``radius`` steps of its 4-neighbourhood (cross dilation)."""
    out = mask.copy()
    for _ in range(radius):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def shift(a: np.ndarray, dy: int, dx: int, fill: Any) -> np.ndarray:
    """b[y, x] = a[y + dy, x + dx] (``fill`` outside the image)."""
    out = np.full_like(a, fill)
    h, w = a.shape
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy),
                                                                 slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx),
                                                                 slice(-dx, w))
    out[yd, xd] = a[ys, xs]
    return out
