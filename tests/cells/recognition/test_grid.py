"""The uniform grid of fixed-radius searches (cells/recognition/grid.py)."""

import numpy as np
from scipy.spatial import cKDTree

from cells.recognition.grid import MAX_CELLS, build_grid, nearest_within


def test_the_nearest_point_within_the_radius_is_the_kd_trees():
    rng = np.random.default_rng(4)
    points = rng.uniform(0, 0.2, (4000, 3))
    queries = rng.uniform(-0.02, 0.22, (2000, 3))
    radius = 0.006
    lo, cell, dims, starts, order = build_grid(points, radius)
    partner = np.empty(len(queries), np.int64)
    pairs, total = nearest_within(queries, points[order], starts, lo, cell, dims, radius,
                                  partner)
    dist, idx = cKDTree(points).query(queries, distance_upper_bound=radius)
    found = np.isfinite(dist)
    assert 0 < pairs == found.sum() < len(queries)  # some have none in reach
    assert np.array_equal(np.where(partner >= 0, order[np.maximum(partner, 0)], -1),
                          np.where(found, idx, -1))
    assert np.isclose(total, (dist[found] ** 2).sum())


def test_cells_grow_rather_than_exceed_the_bound():
    points = np.array([[0.0, 0, 0], [3.0, 2.0, 1.0]])
    _, cell, dims, starts, order = build_grid(points, 1e-4)
    assert dims.prod() <= MAX_CELLS and cell > 1e-4
    assert len(starts) == dims.prod() + 1 and sorted(order) == [0, 1]
    _, _, dims, starts, order = build_grid(np.zeros((0, 3)), 0.01)  # nothing to hold
    assert dims.prod() == 1 and len(order) == 0
