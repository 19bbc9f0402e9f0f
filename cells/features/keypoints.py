"""3D keypoint detectors on unorganized points (N, 3), metres; each returns point indices.

- uniform sampling: the point nearest each occupied voxel's centroid (PCL UniformSampling);
- ISS: Open3D's intrinsic shape signatures (Zhong 2009);
- 3D SIFT: extrema of a difference-of-Gaussians scale space of the surface curvature, as
  PCL's SIFTKeypoint does on curvature (Lowe 2004, Rusu & Cousins 2011).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def uniform_keypoints(points: np.ndarray, radius: float) -> np.ndarray:
    """Indices of the points nearest the centroid of each ``radius``-sized voxel."""
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return np.zeros(0, np.int64)
    cells = np.floor(points / radius).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    # one integer per voxel: a 1-D unique is several times faster than unique rows
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    centroids = np.zeros((len(counts), 3))
    np.add.at(centroids, inverse, points)
    centroids /= counts[:, None]
    d = np.linalg.norm(points - centroids[inverse], axis=1)
    order = np.lexsort((d, inverse))  # by voxel, nearest first
    first = np.ones(len(order), bool)
    first[1:] = inverse[order[1:]] != inverse[order[:-1]]
    return np.sort(order[first])


def iss_keypoints(points: np.ndarray, salient_radius: float, non_max_radius: float,
                  gamma_21: float = 0.975, gamma_32: float = 0.975,
                  min_neighbors: int = 5) -> np.ndarray:
    """Indices of ISS keypoints (Open3D ``compute_iss_keypoints``)."""
    from cells.o3d import open3d as o3d
    if len(points) == 0:
        return np.zeros(0, np.int64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    kp = o3d.geometry.keypoint.compute_iss_keypoints(
        pcd, salient_radius=salient_radius, non_max_radius=non_max_radius,
        gamma_21=gamma_21, gamma_32=gamma_32, min_neighbors=min_neighbors)
    found = np.asarray(kp.points)
    if len(found) == 0:
        return np.zeros(0, np.int64)
    _, idx = cKDTree(points).query(found)
    return np.unique(idx)


def curvature(points: np.ndarray, radius: float, tree: cKDTree | None = None) -> np.ndarray:
    """Surface variation λ0 / (λ0 + λ1 + λ2) of each point's neighbourhood (N,)."""
    tree = tree or cKDTree(points)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(len(points))])
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(len(points))])
    n = np.bincount(i, minlength=len(points)).astype(np.float64)
    mean = np.zeros((len(points), 3))
    np.add.at(mean, i, points[j])
    mean /= n[:, None]
    d = points[j] - mean[i]
    cov = np.zeros((len(points), 3, 3))
    np.add.at(cov, i, d[:, :, None] * d[:, None, :])
    cov /= n[:, None, None]
    eig = np.linalg.eigvalsh(cov)
    total = eig.sum(axis=1)
    return np.where(total > 0, eig[:, 0] / np.maximum(total, 1e-30), 0.0)


def sift_keypoints(points: np.ndarray, min_scale: float, octaves: int = 3,
                   scales_per_octave: int = 2, min_contrast: float = 1e-3) -> np.ndarray:
    """Indices of 3D SIFT keypoints: points whose difference-of-Gaussians response of the
    curvature is a maximum or minimum over their neighbourhood in space and scale."""
    points = np.asarray(points, np.float64)
    if len(points) < 10:
        return np.zeros(0, np.int64)
    tree = cKDTree(points)
    signal = curvature(points, 2 * min_scale, tree)
    sigmas = [min_scale * 2 ** (k / scales_per_octave)
              for k in range(octaves * scales_per_octave + 3)]
    smoothed = []
    for sigma in sigmas:  # Gaussian-weighted mean of the curvature within 3 sigma
        pairs = tree.query_pairs(3 * sigma, output_type="ndarray")
        i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(len(points))])
        j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(len(points))])
        w = np.exp(-np.sum((points[i] - points[j]) ** 2, axis=1) / (2 * sigma ** 2))
        smoothed.append(np.bincount(i, w * signal[j], len(points)) /
                        np.bincount(i, w, len(points)))
    dog = np.diff(np.array(smoothed), axis=0)  # (S-1, N)
    keep = np.zeros(len(points), bool)
    for k in range(1, len(dog) - 1):
        pairs = tree.query_pairs(sigmas[k], output_type="ndarray")
        i = np.concatenate([pairs[:, 0], pairs[:, 1]])
        j = np.concatenate([pairs[:, 1], pairs[:, 0]])
        hi = np.maximum(dog[k - 1], dog[k + 1])
        lo = np.minimum(dog[k - 1], dog[k + 1])
        nmax, nmin = hi.copy(), lo.copy()
        np.maximum.at(nmax, i, dog[k, j])
        np.minimum.at(nmin, i, dog[k, j])
        strong = np.abs(dog[k]) > min_contrast * np.abs(signal).max()
        keep |= strong & ((dog[k] > nmax) | (dog[k] < nmin))
    return np.flatnonzero(keep)
