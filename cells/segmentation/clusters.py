"""Euclidean clustering of points: connected components of the points closer than a
link distance (KD-tree pairs; PCL's EuclideanClusterExtraction)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def euclidean_components(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Component id per point (N, 3): points closer than ``tolerance`` (m) are linked."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def euclidean_clusters(points: np.ndarray, tolerance: float, min_size: int
                       ) -> list[np.ndarray]:
    """Index arrays of the clusters of points (N, 3), largest first, at least
    ``min_size`` points each."""
    if len(points) < min_size:
        return []
    comp = euclidean_components(points, tolerance)
    sizes = np.bincount(comp)
    order = np.argsort(-sizes)
    return [np.flatnonzero(comp == c) for c in order if sizes[c] >= min_size]
