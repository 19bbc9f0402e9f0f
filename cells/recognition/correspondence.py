"""Model-to-scene correspondences, their grouping into object hypotheses, and poses.

- matching: nearest model descriptor of each scene descriptor below a squared distance,
  optionally with Lowe's ratio test against the second nearest; found by brute force in
  blocks of one matrix product (in SHOT's 352 dimensions a KD-tree visits nearly every
  leaf: 10-25x slower), the distances of the chosen ones then computed exactly;
- geometric consistency grouping: Chen & Bhanu, "3D free-form object recognition in range
  images using local surface patches", PRL 2007 — correspondences whose pairwise distances
  agree in model and scene within ``size`` are grown greedily from the best ones;
- Hough 3D voting: Tombari & Di Stefano, "Object Recognition in 3D Scenes with Occlusions
  and Clutter by Hough Voting", PSIVT 2010 — each correspondence votes, through the two
  local reference frames, for where the model's reference point lies in the scene;
- pose: Kabsch/Umeyama SVD inside RANSAC on each group, then ICP (``grid_icp.py``) and
  hypothesis verification against the organized depth image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Correspondences:
    """``model_idx[i]`` (a model keypoint row) matches ``scene_idx[i]`` (a scene keypoint
    row) at squared descriptor distance ``dist2[i]``."""

    model_idx: np.ndarray
    scene_idx: np.ndarray
    dist2: np.ndarray

    def __len__(self) -> int:
        return len(self.model_idx)

    def take(self, rows: np.ndarray) -> Correspondences:
        return Correspondences(self.model_idx[rows], self.scene_idx[rows], self.dist2[rows])


BLOCK = 4_000_000  # distances held at once (32 MB)


def nearest_descriptors(model_desc: np.ndarray, scene_desc: np.ndarray, kk: int
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Distances and rows (S, kk) of the ``kk`` nearest of the M model descriptors (M, D)
    to each of the S scene descriptors (S, D), nearest first (ties: the lower row). Found
    on ``|a|² + |b|² − 2a·b`` one block of scene rows at a time, then the chosen ones'
    distances computed exactly; non-finite descriptors are infinitely far."""
    model = np.asarray(model_desc, np.float64)
    scene = np.asarray(scene_desc, np.float64)
    model_sq = np.einsum("ij,ij->i", model, model)
    dist = np.empty((len(scene), kk))
    idx = np.empty((len(scene), kk), np.int64)
    step = max(1, BLOCK // max(len(model), 1))
    for start in range(0, len(scene), step):
        block = scene[start:start + step]
        d2 = np.einsum("ij,ij->i", block, block)[:, None] + model_sq[None] - 2 * block @ model.T
        d2[~np.isfinite(d2)] = np.inf
        if kk == 1:
            rows = d2.argmin(axis=1)[:, None]
        else:
            part = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
            rows = np.take_along_axis(part, np.argsort(np.take_along_axis(d2, part, 1), 1,
                                                       kind="stable"), 1)
        exact = np.linalg.norm(block[:, None, :] - model[rows], axis=2)
        exact[~np.isfinite(exact)] = np.inf
        order = np.argsort(exact, axis=1, kind="stable")
        dist[start:start + step] = np.take_along_axis(exact, order, 1)
        idx[start:start + step] = np.take_along_axis(rows, order, 1)
    return dist, idx


def match(model_desc: np.ndarray, scene_desc: np.ndarray, max_dist2: float,
          ratio: float = 1.0, k: int = 1) -> Correspondences:
    """The ``k`` nearest model descriptors of each scene descriptor, kept when the
    squared distance is below ``max_dist2`` and (ratio < 1) the nearest / second nearest
    distance is below ``ratio``."""
    empty = Correspondences(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if len(model_desc) == 0 or len(scene_desc) == 0:
        return empty
    kk = min(max(k, 2 if ratio < 1 else 1), len(model_desc))
    dist, idx = nearest_descriptors(model_desc, scene_desc, kk)
    finite = np.isfinite(dist) & (np.linalg.norm(scene_desc, axis=1) > 0)[:, None]
    keep = finite & (dist ** 2 < max_dist2)
    keep[:, min(k, kk):] = False
    if ratio < 1 and kk >= 2:
        keep[:, 0] &= dist[:, 0] < ratio * np.maximum(dist[:, 1], 1e-12)
    rows, cols = np.nonzero(keep)
    return Correspondences(idx[rows, cols].astype(np.int64), rows.astype(np.int64),
                           dist[rows, cols] ** 2)


def group_geometric_consistency(corr: Correspondences, model_kp: np.ndarray,
                                scene_kp: np.ndarray, size: float, threshold: int,
                                reach: float | None = None) -> list[np.ndarray]:
    """Groups (rows of ``corr``) of mutually consistent correspondences, best first.

    A group grows from a seed (best descriptor distance first) by adding, in order of
    descriptor distance, each correspondence consistent with every member: pairwise
    distances agree within ``size`` in model and scene, and (with ``reach``, the model's
    size) its scene keypoint lies within ``reach`` of the others'.
    """
    if len(corr) < threshold:
        return []
    m, s = model_kp[corr.model_idx], scene_kp[corr.scene_idx]
    dm = np.linalg.norm(m[:, None] - m[None], axis=2)
    ds = np.linalg.norm(s[:, None] - s[None], axis=2)
    consistent = (np.abs(dm - ds) < size) & (dm > 0.5 * size)  # and distinct model points
    if reach is not None:
        consistent &= ds < reach
    order = np.argsort(corr.dist2, kind="stable")
    used = np.zeros(len(corr), bool)
    groups = []
    for seed in order:
        if used[seed] or consistent[seed].sum() < threshold - 1:
            continue
        ok = consistent[seed] & ~used
        members = [seed]
        for c in order[ok[order]]:  # candidates, best first
            if ok[c]:
                members.append(c)
                ok &= consistent[c]
        if len(members) >= threshold:
            members = np.array(members)
            used[members] = True
            groups.append(members)
    return groups


def group_hough(corr: Correspondences, model_kp: np.ndarray, model_frames: np.ndarray,
                model_ref: np.ndarray, scene_kp: np.ndarray, scene_frames: np.ndarray,
                bin_size: float, threshold: float) -> list[np.ndarray]:
    """Groups of correspondences voting for the same model reference point in the scene
    (votes spread over the 8 neighbouring bins by trilinear interpolation)."""
    if len(corr) == 0:
        return []
    mi, si = corr.model_idx, corr.scene_idx
    local = np.einsum("nij,nj->ni", model_frames[mi], model_ref - model_kp[mi])
    votes = scene_kp[si] + np.einsum("nji,nj->ni", scene_frames[si], local)
    grid = votes / bin_size - 0.5
    base = np.floor(grid).astype(np.int64)
    frac = grid - base
    weights: dict[tuple[int, int, int], float] = {}
    members: dict[tuple[int, int, int], list[int]] = {}
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (np.where(dx, frac[:, 0], 1 - frac[:, 0]) *
                     np.where(dy, frac[:, 1], 1 - frac[:, 1]) *
                     np.where(dz, frac[:, 2], 1 - frac[:, 2]))
                cells = base + np.array([dx, dy, dz])
                for r, (cell, wr) in enumerate(zip(map(tuple, cells), w)):
                    weights[cell] = weights.get(cell, 0.0) + float(wr)
                    if wr > 0.1:
                        members.setdefault(cell, []).append(r)
    ranked = sorted((c for c, w in weights.items() if w >= threshold),
                    key=lambda c: -weights[c])
    used = np.zeros(len(corr), bool)
    groups = []
    for cell in ranked:
        rows = np.array([r for r in members.get(cell, []) if not used[r]], np.int64)
        if len(rows) >= max(3, int(threshold)):
            used[rows] = True
            groups.append(rows)
    return groups


def kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The (4, 4) rigid transform minimizing Σ |T src − dst|² (Umeyama without scale)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1, 1, d]) @ u.T
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, cd - r @ cs
    return t


def ransac_pose(src: np.ndarray, dst: np.ndarray, inlier: float, iterations: int = 200,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(pose, inlier mask) of correspondences src[i] ↔ dst[i] by 3-point RANSAC, refit on
    the inliers."""
    n = len(src)
    if n < 3:
        return np.eye(4), np.zeros(n, bool)
    rng = np.random.default_rng(seed)
    samples = np.argsort(rng.random((iterations, n)), axis=1)[:, :3]  # 3 distinct each
    a, b = src[samples], dst[samples]  # (I, 3, 3)
    ca, cb = a.mean(axis=1, keepdims=True), b.mean(axis=1, keepdims=True)
    h = np.einsum("ikj,ikl->ijl", a - ca, b - cb)
    u, sv, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("ijk,ilj->ikl", vt, u)))
    d[d == 0] = 1
    fix = np.ones((iterations, 3))
    fix[:, 2] = d
    r = np.einsum("ikj,ik,ilk->ijl", vt, fix, u)  # V diag(1, 1, d) U^T
    t = cb[:, 0] - np.einsum("ijk,ik->ij", r, ca[:, 0])
    moved = np.einsum("ijk,nk->inj", r, src) + t[:, None]
    inl = np.linalg.norm(moved - dst[None], axis=2) < inlier  # (I, N)
    inl[sv[:, 1] < 1e-6] = False  # degenerate (collinear) samples
    counts = inl.sum(axis=1)
    best = inl[int(np.argmax(counts))]
    if best.sum() < 3:
        return np.eye(4), best
    return kabsch(src[best], dst[best]), best
