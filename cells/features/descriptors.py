"""Local 3D shape descriptors at keypoints; points (N, 3) metres, unit normals (N, 3).

Every function returns (K, D) float32 for K keypoints, each row of unit length (so one
squared-distance threshold suits every kind; zeros where a keypoint has no neighbours),
and is vectorized over all keypoint–neighbour pairs at once.

- SHOT, 352-D: Tombari, Salti & Di Stefano, "Unique Signatures of Histograms for Local
  Surface Description", ECCV 2010 — a repeatable local reference frame (weighted
  covariance, signs disambiguated by the majority of neighbours) and 32 spatial volumes
  (8 azimuth × 2 elevation × 2 radial) each holding an 11-bin histogram of the cosine
  between the neighbours' normals and the frame's z axis, with quadrilinear interpolation.
- Spin image, 153-D (image width 8: 9 × 17 bins): Johnson & Hebert, "Using Spin Images
  for Efficient Object Recognition in Cluttered 3D Scenes", PAMI 1999; bilinear binning,
  neighbours whose normal is within the support angle.
- PFH, 125-D: Rusu, Marton, Blodow & Beetz, "Persistent Point Feature Histograms for 3D
  Point Clouds", IAS 2008 — Darboux-frame angles of every neighbour pair, 5 bins each.
- FPFH, 33-D: Open3D's ``compute_fpfh_feature`` (Rusu, Blodow & Beetz, ICRA 2009).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

SHOT_DIM, SPIN_DIM, PFH_DIM, FPFH_DIM = 352, 153, 125, 33


def _pairs(points: np.ndarray, keypoints: np.ndarray, radius: float,
           tree: cKDTree | None = None, normals: np.ndarray | None = None,
           min_cos: float = -1.0) -> tuple[np.ndarray, np.ndarray]:
    """(keypoint row k, neighbour index j) for every neighbour within ``radius``; with
    ``normals``, only neighbours whose normal is within acos(min_cos) of the keypoint's
    (the surface a sensor sees together with the keypoint: a thin part's far side, which
    a full model has and a view never shows, is left out)."""
    tree = tree or cKDTree(points)
    lists = tree.query_ball_point(points[keypoints], radius)
    lengths = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    k = np.repeat(np.arange(len(keypoints)), lengths)
    j = np.fromiter((i for x in lists for i in x), np.int64, int(lengths.sum()))
    if normals is not None and min_cos > -1:
        keep = np.einsum("ij,ij->i", normals[j], normals[keypoints][k]) >= min_cos
        k, j = k[keep], j[keep]
    return k, j


def local_frames(points: np.ndarray, keypoints: np.ndarray, radius: float,
                 tree: cKDTree | None = None, normals: np.ndarray | None = None,
                 min_cos: float = -1.0) -> np.ndarray:
    """SHOT's local reference frame of each keypoint: (K, 3, 3), rows x, y, z."""
    k, j = _pairs(points, keypoints, radius, tree, normals, min_cos)
    kp = points[keypoints]
    d = points[j] - kp[k]
    w = np.maximum(radius - np.linalg.norm(d, axis=1), 0.0)
    cov = np.zeros((len(keypoints), 3, 3))
    np.add.at(cov, k, w[:, None, None] * d[:, :, None] * d[:, None, :])
    wsum = np.bincount(k, w, len(keypoints))
    cov /= np.maximum(wsum, 1e-30)[:, None, None]
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues; columns
    x, z = vecs[:, :, 2].copy(), vecs[:, :, 0].copy()
    for axis in (x, z):  # point the axis where most neighbours are; ties by the sum
        proj = np.einsum("ij,ij->i", d, axis[k])
        side = np.bincount(k, (proj > 0).astype(float), len(keypoints))
        other = np.bincount(k, (proj < 0).astype(float), len(keypoints))
        total = np.bincount(k, proj, len(keypoints))
        flip = (side < other) | ((side == other) & (total < 0))
        axis[flip] *= -1
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def shot(points: np.ndarray, normals: np.ndarray, keypoints: np.ndarray, radius: float,
         frames: np.ndarray | None = None, min_cos: float = -1.0
         ) -> tuple[np.ndarray, np.ndarray]:
    """SHOT descriptors (K, 352) and the local frames (K, 3, 3) they were computed in."""
    tree = cKDTree(points)
    if frames is None:
        frames = local_frames(points, keypoints, radius, tree, normals, min_cos)
    k, j = _pairs(points, keypoints, radius, tree, normals, min_cos)
    K = len(keypoints)
    d = points[j] - points[keypoints][k]
    local = np.einsum("nij,nj->ni", frames[k], d)  # neighbour in the keypoint's frame
    dist = np.linalg.norm(local, axis=1)
    valid = dist > 1e-9
    k, j, local, dist = k[valid], j[valid], local[valid], dist[valid]
    cos = np.clip(np.einsum("ij,ij->i", normals[j], frames[k, 2]), -1, 1)
    # cosine bin (11), interpolated
    cb = (cos + 1) / 2 * 11 - 0.5
    c0 = np.floor(cb).astype(np.int64)
    cf = cb - c0
    # azimuth (8) interpolated cyclically, elevation (2), radial (2)
    az = np.arctan2(local[:, 1], local[:, 0])
    ab = (az + np.pi) / (2 * np.pi) * 8 - 0.5
    a0 = np.floor(ab).astype(np.int64)
    af = ab - a0
    el = local[:, 2] / dist  # sin(elevation)
    eb = (el + 1) / 2 * 2 - 0.5
    e0 = np.floor(eb).astype(np.int64)
    ef = eb - e0
    rb = dist / radius * 2 - 0.5
    r0 = np.floor(rb).astype(np.int64)
    rf = rb - r0
    hist = np.zeros((K, 2, 2, 8, 11))
    for dc, wc in ((0, 1 - cf), (1, cf)):
        ci = c0 + dc
        okc = (ci >= 0) & (ci < 11)
        for da, wa in ((0, 1 - af), (1, af)):
            ai = (a0 + da) % 8
            for de, we in ((0, 1 - ef), (1, ef)):
                ei = e0 + de
                oke = (ei >= 0) & (ei < 2)
                for dr, wr in ((0, 1 - rf), (1, rf)):
                    ri = r0 + dr
                    ok = okc & oke & (ri >= 0) & (ri < 2)
                    np.add.at(hist, (k[ok], ri[ok], ei[ok], ai[ok], ci[ok]),
                              (wc * wa * we * wr)[ok])
    out = hist.reshape(K, SHOT_DIM)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.maximum(norm, 1e-12)).astype(np.float32), frames


def spin_images(points: np.ndarray, normals: np.ndarray, keypoints: np.ndarray,
                radius: float, width: int = 8, support_angle_cos: float = 0.0) -> np.ndarray:
    """Spin images (K, (width + 1) × (2 width + 1)); α radial, β along the normal."""
    k, j = _pairs(points, keypoints, radius)
    n = normals[keypoints][k]
    d = points[j] - points[keypoints][k]
    beta = np.einsum("ij,ij->i", d, n)
    alpha = np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d) - beta ** 2, 0))
    keep = np.einsum("ij,ij->i", normals[j], n) >= support_angle_cos
    k, alpha, beta = k[keep], alpha[keep], beta[keep]
    size = radius / width
    ab, bb = alpha / size, (beta + radius) / size
    a0, b0 = np.floor(ab).astype(np.int64), np.floor(bb).astype(np.int64)
    af, bf = ab - a0, bb - b0
    rows, cols = width + 1, 2 * width + 1
    hist = np.zeros((len(keypoints), rows, cols))
    for da, wa in ((0, 1 - af), (1, af)):
        for db, wb in ((0, 1 - bf), (1, bf)):
            ai, bi = a0 + da, b0 + db
            ok = (ai >= 0) & (ai < rows) & (bi >= 0) & (bi < cols)
            np.add.at(hist, (k[ok], ai[ok], bi[ok]), (wa * wb)[ok])
    out = hist.reshape(len(keypoints), rows * cols)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.maximum(norm, 1e-12)).astype(np.float32)


def _darboux(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PFH's pair features (α, φ, θ) with the source chosen as in Rusu 2008."""
    d = p2 - p1
    dist = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    d = d / dist
    swap = np.abs(np.einsum("ij,ij->i", n1, d)) < np.abs(np.einsum("ij,ij->i", n2, d))
    ns, nt = np.where(swap[:, None], n2, n1), np.where(swap[:, None], n1, n2)
    d = np.where(swap[:, None], -d, d)
    u = ns
    v = np.cross(d, u)
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    w = np.cross(u, v)
    alpha = np.einsum("ij,ij->i", v, nt)
    phi = np.einsum("ij,ij->i", u, d)
    theta = np.arctan2(np.einsum("ij,ij->i", w, nt), np.einsum("ij,ij->i", u, nt))
    return alpha, phi, theta


def pfh(points: np.ndarray, normals: np.ndarray, keypoints: np.ndarray, radius: float,
        max_neighbors: int = 40, seed: int = 0) -> np.ndarray:
    """PFH descriptors (K, 125) over all pairs of (at most ``max_neighbors``) neighbours."""
    tree = cKDTree(points)
    lists = tree.query_ball_point(points[keypoints], radius)
    rng = np.random.default_rng(seed)
    out = np.zeros((len(keypoints), PFH_DIM), np.float32)
    rows, a_idx, b_idx = [], [], []
    for r, nb in enumerate(lists):
        nb = np.asarray(nb)
        if len(nb) > max_neighbors:
            nb = rng.choice(nb, max_neighbors, replace=False)
        if len(nb) < 3:
            continue
        ia, ib = np.triu_indices(len(nb), 1)
        rows.append(np.full(len(ia), r))
        a_idx.append(nb[ia])
        b_idx.append(nb[ib])
    if not rows:
        return out
    row = np.concatenate(rows)
    a, b = np.concatenate(a_idx), np.concatenate(b_idx)
    alpha, phi, theta = _darboux(points[a], normals[a], points[b], normals[b])
    bins = (np.clip(((alpha + 1) / 2 * 5).astype(int), 0, 4) * 25 +
            np.clip(((phi + 1) / 2 * 5).astype(int), 0, 4) * 5 +
            np.clip(((theta + np.pi) / (2 * np.pi) * 5).astype(int), 0, 4))
    hist = np.zeros((len(keypoints), PFH_DIM))
    np.add.at(hist, (row, bins), 1.0)
    norm = np.linalg.norm(hist, axis=1, keepdims=True)  # unit length, as SHOT and spin
    return (hist / np.maximum(norm, 1e-12)).astype(np.float32)


def fpfh(points: np.ndarray, normals: np.ndarray, keypoints: np.ndarray, radius: float
         ) -> np.ndarray:
    """FPFH descriptors (K, 33) from Open3D, computed over all points, kept at keypoints."""
    from cells.o3d import open3d as o3d
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    feat = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=100))
    out = np.asarray(feat.data).T[keypoints]
    norm = np.linalg.norm(out, axis=1, keepdims=True)  # unit length: one distance scale
    return (out / np.maximum(norm, 1e-12)).astype(np.float32)
