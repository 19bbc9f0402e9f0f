"""A uniform grid over points for fixed-radius searches in numba kernels.

Cells are at least as wide as the search radius, so a ball of that radius touches at
most two cells per axis; the points are sorted by cell (a counting sort, stable), each
cell's run given by ``starts``. The PPF pair search, the ICP's nearest partners and the
clutter cue's nearest model points all search one. Where cells of the radius would be
more than ``MAX_CELLS`` (a short radius over a wide cloud) they grow instead, so memory
stays bounded.
"""

from __future__ import annotations

import numba
import numpy as np

MAX_CELLS = 1 << 20  # grid cells at most (8 MiB of cell starts)


@numba.njit(cache=True, nogil=True)
def build_grid(points: np.ndarray, radius: float) -> tuple[np.ndarray, float, np.ndarray,
                                                           np.ndarray, np.ndarray]:
    """The grid of points (N, 3): low corner (3,), cell width, cells per axis (3,),
    each cell's first row in ``order`` (cells + 1,), and the point indices by cell (N,)."""
    # (loops and one kind of allocation: numba compiles each numpy overload anew, and
    # this grid is compiled into every kernel that searches one)
    lo = np.zeros(3, np.float64)
    span = np.zeros(3, np.float64)
    for a in range(3):
        if len(points):
            low, high = points[0, a], points[0, a]
            for n in range(1, len(points)):
                low = min(low, points[n, a])
                high = max(high, points[n, a])
            lo[a], span[a] = low, high - low
    cell = max(radius, ((span[0] + 1e-9) * (span[1] + 1e-9) * (span[2] + 1e-9) /
                        MAX_CELLS) ** (1 / 3))
    dims = np.zeros(3, np.int64)
    while True:  # (the partial cells at the ends can tip the count over the bound)
        for a in range(3):
            dims[a] = np.int64(span[a] / cell) + 1
        if dims[0] * dims[1] * dims[2] <= MAX_CELLS:
            break
        cell *= 1.05
    starts = np.zeros(dims[0] * dims[1] * dims[2] + 1, np.int64)
    key = np.zeros(len(points), np.int64)
    for n in range(len(points)):
        key[n] = cell_of(points[n], lo, cell, dims)
        starts[key[n] + 1] += 1
    for c in range(len(starts) - 1):
        starts[c + 1] += starts[c]
    order = np.zeros(len(points), np.int64)
    fill = np.zeros(len(starts) - 1, np.int64)
    for c in range(len(fill)):
        fill[c] = starts[c]
    for n in range(len(points)):
        order[fill[key[n]]] = n
        fill[key[n]] += 1
    return lo, cell, dims, starts, order


@numba.njit(cache=True, nogil=True)
def cell_of(p: np.ndarray, lo: np.ndarray, cell: float, dims: np.ndarray) -> np.int64:
    """The cell index of point p (3,), clamped into the grid."""
    i = min(max(np.int64((p[0] - lo[0]) / cell), 0), dims[0] - 1)
    j = min(max(np.int64((p[1] - lo[1]) / cell), 0), dims[1] - 1)
    k = min(max(np.int64((p[2] - lo[2]) / cell), 0), dims[2] - 1)
    return (i * dims[1] + j) * dims[2] + k


@numba.njit(cache=True, nogil=True)
def cell_range(p: np.ndarray, radius: float, lo: np.ndarray, cell: float,
               dims: np.ndarray) -> tuple[int, int, int, int, int, int]:
    """The first and last cell per axis (i0, i1, j0, j1, k0, k1) that the ball of
    ``radius`` around p (3,) touches."""
    i0 = max(np.int64(np.floor((p[0] - radius - lo[0]) / cell)), 0)
    j0 = max(np.int64(np.floor((p[1] - radius - lo[1]) / cell)), 0)
    k0 = max(np.int64(np.floor((p[2] - radius - lo[2]) / cell)), 0)
    i1 = min(np.int64(np.floor((p[0] + radius - lo[0]) / cell)), dims[0] - 1)
    j1 = min(np.int64(np.floor((p[1] + radius - lo[1]) / cell)), dims[1] - 1)
    k1 = min(np.int64(np.floor((p[2] + radius - lo[2]) / cell)), dims[2] - 1)
    return i0, i1, j0, j1, k0, k1


@numba.njit(cache=True, nogil=True)
def nearest_within(queries: np.ndarray, pts: np.ndarray, starts: np.ndarray,
                   lo: np.ndarray, cell: float, dims: np.ndarray, radius: float,
                   partner: np.ndarray) -> tuple[int, float]:
    """Each query's (Q, 3) nearest point of ``pts`` — the grid's points in cell order,
    ``points[order]`` — nearer than ``radius`` into ``partner`` (Q,), as a row of ``pts``
    (−1: none); returns (pairs, the sum of their squared distances)."""
    pairs, total = 0, 0.0
    radius2 = radius * radius
    for m in range(len(queries)):
        best, best_d = -1, radius2
        i0, i1, j0, j1, k0, k1 = cell_range(queries[m], radius, lo, cell, dims)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    c = (i * dims[1] + j) * dims[2] + k
                    for n in range(starts[c], starts[c + 1]):
                        d0 = pts[n, 0] - queries[m, 0]
                        d1 = pts[n, 1] - queries[m, 1]
                        d2 = pts[n, 2] - queries[m, 2]
                        dd = d0 * d0 + d1 * d1 + d2 * d2
                        if dd < best_d:
                            best, best_d = n, dd
        partner[m] = best
        if best >= 0:
            pairs += 1
            total += best_d
    return pairs, total


@numba.njit(cache=True, nogil=True)
def cells_of_box(low: np.ndarray, high: np.ndarray, lo: np.ndarray, cell: float,
                 dims: np.ndarray) -> tuple[int, int, int, int, int, int]:
    """The first and last cell per axis (i0, i1, j0, j1, k0, k1) that the box
    [low, high] (3,) overlaps, clamped into the grid (whose cells hold every point)."""
    i0 = min(max(np.int64(np.floor((low[0] - lo[0]) / cell)), 0), dims[0] - 1)
    j0 = min(max(np.int64(np.floor((low[1] - lo[1]) / cell)), 0), dims[1] - 1)
    k0 = min(max(np.int64(np.floor((low[2] - lo[2]) / cell)), 0), dims[2] - 1)
    i1 = min(max(np.int64(np.floor((high[0] - lo[0]) / cell)), 0), dims[0] - 1)
    j1 = min(max(np.int64(np.floor((high[1] - lo[1]) / cell)), 0), dims[1] - 1)
    k1 = min(max(np.int64(np.floor((high[2] - lo[2]) / cell)), 0), dims[2] - 1)
    return i0, i1, j0, j1, k0, k1


class PointGrid:
    """Points (N, 3) in a grid (``build_grid``) for nearest-point searches of up to
    ``radius`` (m) and box queries, built once and searched by many kernels: the scene
    of a frame, searched by every hypothesis' verification.

    ``sorted`` is ``points[order]``: the kernels walk cells in that order and give rows
    of ``points`` back through ``order``."""

    def __init__(self, points: np.ndarray, radius: float):
        self.points = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
        self.radius = float(radius)
        self.lo, self.cell, self.dims, self.starts, self.order = build_grid(self.points,
                                                                            self.radius)
        self.sorted = self.points[self.order]

    def __len__(self) -> int:
        return len(self.points)

    def nearest(self, queries: np.ndarray, radius: float | None = None) -> np.ndarray:
        """(Q,) the row of ``points`` nearest each query (Q, 3) nearer than ``radius``
        (at most the grid's; default it), −1 where none is."""
        radius = self.radius if radius is None else float(radius)
        if radius > self.radius:
            raise ValueError(f"a search of {radius} m in a grid for {self.radius} m")
        partner = np.empty(len(queries), np.int64)
        nearest_within(np.ascontiguousarray(queries, np.float64).reshape(-1, 3),
                       self.sorted, self.starts, self.lo, self.cell, self.dims, radius,
                       partner)
        return np.where(partner >= 0, self.order[np.maximum(partner, 0)], -1)
