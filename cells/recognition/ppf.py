"""Point-pair-feature voting: Drost, Ulrich, Navab & Ilic, "Model Globally, Match Locally:
Efficient and Robust 3D Object Recognition", CVPR 2010.

Every pair of model points (m_r, m_i) with normals is described by
F = (‖d‖, ∠(n_r, d), ∠(n_i, d), ∠(n_r, n_i)), quantized, and stored in a table with the
angle α_m that turns the pair, once m_r is at the origin with n_r along x, into a
canonical half-plane. A scene reference point s_r paired with its neighbours looks its
pairs up; each hit votes for (model point m_r, α = α_m − α_s). The peaks give poses
T = T_s⁻¹ R_x(α) T_m, which are clustered and averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def _align(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms moving each point to the origin with its normal along +x."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    x = np.array([1.0, 0, 0])
    axis = np.cross(n, x)
    s = np.linalg.norm(axis, axis=1)
    c = n @ x
    angle = np.arctan2(s, c)
    axis = np.where(s[:, None] > 1e-9, axis / np.maximum(s, 1e-12)[:, None],
                    np.array([0.0, 0, 1]))
    k = np.zeros((len(n), 3, 3))
    k[:, 0, 1], k[:, 0, 2] = -axis[:, 2], axis[:, 1]
    k[:, 1, 0], k[:, 1, 2] = axis[:, 2], -axis[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -axis[:, 1], axis[:, 0]
    r = (np.eye(3) + np.sin(angle)[:, None, None] * k +
         (1 - np.cos(angle))[:, None, None] * (k @ k))
    t = np.zeros((len(n), 4, 4))
    t[:, :3, :3] = r
    t[:, :3, 3] = -np.einsum("nij,nj->ni", r, points)
    t[:, 3, 3] = 1
    return t


def _features(p1, n1, p2, n2, dist_step, angle_step):
    d = p2 - p1
    dist = np.linalg.norm(d, axis=1)
    dn = d / np.maximum(dist, 1e-12)[:, None]
    f2 = np.arccos(np.clip(np.einsum("ij,ij->i", n1, dn), -1, 1))
    f3 = np.arccos(np.clip(np.einsum("ij,ij->i", n2, dn), -1, 1))
    f4 = np.arccos(np.clip(np.einsum("ij,ij->i", n1, n2), -1, 1))
    nb = int(np.ceil(np.pi / angle_step)) + 1
    q = (((np.floor(dist / dist_step).astype(np.int64) * nb +
           np.floor(f2 / angle_step).astype(np.int64)) * nb +
          np.floor(f3 / angle_step).astype(np.int64)) * nb +
         np.floor(f4 / angle_step).astype(np.int64))
    return q


def _alpha(align: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Angle about x that brings the aligned partner into the half-plane y > 0, z = 0."""
    p = np.einsum("nij,nj->ni", align[:, :3, :3], other) + align[:, :3, 3]
    return np.arctan2(-p[:, 2], p[:, 1])


@dataclass
class PPFModel:
    points: np.ndarray
    normals: np.ndarray
    align: np.ndarray
    keys: np.ndarray  # sorted feature keys
    ref: np.ndarray  # model reference point index per key entry
    alpha: np.ndarray
    dist_step: float
    angle_step: float


def build_model(points: np.ndarray, normals: np.ndarray, dist_step: float,
                angle_step: float) -> PPFModel:
    """The model's hash table of point pair features (all ordered pairs)."""
    n = len(points)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = i != j
    i, j = i[keep], j[keep]
    align = _align(points, normals)
    keys = _features(points[i], normals[i], points[j], normals[j], dist_step, angle_step)
    alpha = _alpha(align[i], points[j])
    order = np.argsort(keys, kind="stable")
    return PPFModel(points, normals, align, keys[order], i[order], alpha[order], dist_step,
                    angle_step)


def vote(model: PPFModel, scene_pts: np.ndarray, scene_nrm: np.ndarray,
         refs: np.ndarray, reach: float, angle_bins: int = 30, chunk: int = 64
         ) -> tuple[np.ndarray, np.ndarray]:
    """Pose candidates (P, 4, 4) model → scene and their votes (P,), one per scene
    reference point (its best (model point, α) cell); references are voted ``chunk`` at
    a time so memory stays bounded."""
    tree = cKDTree(scene_pts)
    poses, votes = [], []
    for start in range(0, len(refs), chunk):
        p, v = _vote_chunk(model, scene_pts, scene_nrm, refs[start:start + chunk], reach,
                           angle_bins, tree)
        poses.append(p)
        votes.append(v)
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros(0)
    return np.concatenate(poses), np.concatenate(votes)


def _vote_chunk(model: PPFModel, scene_pts: np.ndarray, scene_nrm: np.ndarray,
                refs: np.ndarray, reach: float, angle_bins: int, tree: cKDTree
                ) -> tuple[np.ndarray, np.ndarray]:
    lists = tree.query_ball_point(scene_pts[refs], reach)
    lengths = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    r_row = np.repeat(np.arange(len(refs)), lengths)
    partner = np.fromiter((p for x in lists for p in x), np.int64, int(lengths.sum()))
    ref_pt = refs[r_row]
    keep = partner != ref_pt
    r_row, partner, ref_pt = r_row[keep], partner[keep], ref_pt[keep]
    s_align = _align(scene_pts[refs], scene_nrm[refs])
    keys = _features(scene_pts[ref_pt], scene_nrm[ref_pt], scene_pts[partner],
                     scene_nrm[partner], model.dist_step, model.angle_step)
    a_s = _alpha(s_align[r_row], scene_pts[partner])
    lo = np.searchsorted(model.keys, keys, "left")
    hi = np.searchsorted(model.keys, keys, "right")
    count = hi - lo
    rows = np.repeat(np.arange(len(keys)), count)
    if not len(rows):
        return np.zeros((0, 4, 4)), np.zeros(0)
    offsets = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
    entry = np.repeat(lo, count) + offsets
    alpha = model.alpha[entry] - a_s[rows]
    a_bin = np.floor((alpha + np.pi) / (2 * np.pi) * angle_bins).astype(np.int64) % angle_bins
    cell = (r_row[rows] * len(model.points) + model.ref[entry]) * angle_bins + a_bin
    cells, votes = np.unique(cell, return_counts=True)
    ref_of = cells // (len(model.points) * angle_bins)
    order = np.lexsort((-votes, ref_of))
    first = np.ones(len(order), bool)
    first[1:] = ref_of[order[1:]] != ref_of[order[:-1]]
    best = order[first]
    c = cells[best]
    a_bin = c % angle_bins
    m_ref = (c // angle_bins) % len(model.points)
    rr = c // (len(model.points) * angle_bins)
    angle = (a_bin + 0.5) / angle_bins * 2 * np.pi - np.pi
    rx = np.zeros((len(c), 4, 4))
    rx[:, 0, 0] = 1
    rx[:, 1, 1], rx[:, 1, 2] = np.cos(angle), -np.sin(angle)
    rx[:, 2, 1], rx[:, 2, 2] = np.sin(angle), np.cos(angle)
    rx[:, 3, 3] = 1
    poses = np.linalg.inv(s_align[rr]) @ rx @ model.align[m_ref]
    return poses, votes[best].astype(float)


def cluster_poses(poses: np.ndarray, votes: np.ndarray, max_shift: float,
                  max_angle: float, top: int) -> list[np.ndarray]:
    """Greedy clustering of pose candidates (most votes first); a cluster's pose is its
    best member's. Returns up to ``top`` poses, best clusters first."""
    order = np.argsort(-votes, kind="stable")
    taken = np.zeros(len(poses), bool)
    clusters: list[tuple[float, np.ndarray]] = []
    for i in order:
        if taken[i]:
            continue
        shift = np.linalg.norm(poses[:, :3, 3] - poses[i, :3, 3], axis=1)
        rel = np.einsum("ij,njk->nik", poses[i, :3, :3].T, poses[:, :3, :3])
        cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)
        member = ~taken & (shift < max_shift) & (np.arccos(cos) < max_angle)
        taken |= member
        clusters.append((float(votes[member].sum()), poses[i]))
        if len(clusters) >= 4 * top:
            break
    clusters.sort(key=lambda c: -c[0])
    return [p for _, p in clusters[:top]]
