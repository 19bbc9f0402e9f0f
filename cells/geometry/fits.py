"""Least-squares fits of simple shapes to points."""

from __future__ import annotations

import numpy as np


def fit_circle(uv: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Least-squares circle (centre, radius) through 2-D points (N, 2) — Kåsa 1976."""
    a = np.column_stack([2 * uv, np.ones(len(uv))])
    sol = np.linalg.lstsq(a, (uv ** 2).sum(axis=1), rcond=None)[0]
    r2 = sol[2] + sol[:2] @ sol[:2]
    return (sol[:2], float(np.sqrt(r2))) if r2 > 0 else None
