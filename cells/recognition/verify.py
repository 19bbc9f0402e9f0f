"""Hypothesis verification: does a posed model agree with what the sensor saw?

For each hypothesis the model's points are moved into the camera frame; the ones facing
the camera are projected into the depth image. A projected point is *explained* when a
scene point lies within ``inlier`` of it, *occluded* when the sensor saw something nearer
(allowed), and *in conflict* when the sensor saw through it — depth valid and farther than
the model surface by more than ``inlier`` (Aldoma et al., "A Global Hypotheses
Verification Method for 3D Object Recognition", ECCV 2012, uses the same cues). The score
is (explained − ``conflict_weight`` × conflicts) / facing points — occluded points count
against a hypothesis too, or a pose sunk into a pile would hide its flaws; an object
half hidden by others scores about one half. Accepted hypotheses
are chosen greedily by score, refusing ones whose explained scene points mostly belong
to an accepted one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from cells.types import Intrinsics


@dataclass
class Hypothesis:
    model: str
    pose: np.ndarray  # (4, 4) model -> camera
    score: float = 0.0
    explained: np.ndarray | None = None  # indices of scene points it explains
    visible: int = 0
    conflicts: int = 0
    clutter: int = 0  # scene points continuing its surface past its outline
    cues: np.ndarray | None = None  # silhouette.CUES against the depth image
    colour: np.ndarray | None = None  # (3,) chromaticity of its explained points


def score_hypothesis(h: Hypothesis, model_pts: np.ndarray, model_normals: np.ndarray,
                     scene_pts: np.ndarray, scene_tree: cKDTree, depth: np.ndarray | None,
                     intrinsics: Intrinsics | None, inlier: float,
                     conflict_weight: float, scene_normals: np.ndarray | None = None,
                     clutter_weight: float = 0.0, clutter_radius: float = 0.015,
                     clutter_from: float = -np.inf, self_occlusion: bool = False
                     ) -> Hypothesis:
    r, t = h.pose[:3, :3], h.pose[:3, 3]
    p = model_pts @ r.T + t
    n = model_normals @ r.T
    facing = np.einsum("ij,ij->i", n, -p) > 0
    if intrinsics is not None and self_occlusion:
        facing &= ~hidden_by_itself(p, facing, intrinsics)
    p = p[facing]
    occluded = np.zeros(len(p), bool)
    conflict = np.zeros(len(p), bool)
    if depth is not None and intrinsics is not None and len(p):
        z = p[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.round(intrinsics.fx * p[:, 0] / z + intrinsics.cx).astype(np.int64)
            v = np.round(intrinsics.fy * p[:, 1] / z + intrinsics.cy).astype(np.int64)
        inside = (z > 0) & (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
        seen = np.full(len(p), np.nan)
        seen[inside] = depth[v[inside], u[inside]]
        ok = np.isfinite(seen)
        occluded = ok & (seen < z - inlier)
        conflict = ok & (seen > z + inlier)
    dist, idx = scene_tree.query(p, distance_upper_bound=inlier) if len(p) else (
        np.zeros(0), np.zeros(0, np.int64))
    explained = np.isfinite(dist) & ~occluded
    h.visible, h.conflicts = int((~occluded).sum()), int((conflict & ~explained).sum())
    h.explained = np.unique(idx[explained])
    # over all camera-facing points, occluded ones included: a pose sunk into the pile
    # hides most of itself behind the surface, and must not score as if it were seen
    h.score = (explained.sum() - conflict_weight * h.conflicts) / max(len(p), 1)
    # (only lowers the score: not looked for where the score is already below
    # ``clutter_from``, the acceptance threshold)
    if clutter_weight > 0 and scene_normals is not None and len(p) and \
            h.score >= clutter_from:
        h.clutter = surface_beyond(p, n[facing], scene_pts, scene_normals,
                                   inlier, clutter_radius)
        h.score -= clutter_weight * h.clutter / len(p)
    return h


def hidden_by_itself(points: np.ndarray, facing: np.ndarray, intrinsics: Intrinsics,
                     block: int = 3, depth_margin: float = 0.01) -> np.ndarray:
    """bool (M,): camera-facing model points (camera frame, m) that the posed model hides
    itself — a z-buffer over blocks of ``block`` pixels (the model's samples are sparser
    than pixels); farther than the block's nearest by ``depth_margin``. The flange of a
    bracket hides part of its plate: those points are not the sensor's to see."""
    out = np.zeros(len(points), bool)
    idx = np.flatnonzero(facing & (points[:, 2] > 1e-3))
    if not len(idx):
        return out
    q = points[idx]
    with np.errstate(invalid="ignore", over="ignore"):
        u = np.floor(intrinsics.fx * q[:, 0] / q[:, 2] + intrinsics.cx)
        v = np.floor(intrinsics.fy * q[:, 1] / q[:, 2] + intrinsics.cy)
    inside = (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    idx, q = idx[inside], q[inside]
    if not len(idx):
        return out
    cols = -(-intrinsics.width // block)
    cell = (v[inside].astype(np.int64) // block) * cols + u[inside].astype(np.int64) // block
    cells, which = np.unique(cell, return_inverse=True)
    nearest = np.full(len(cells), np.inf)
    np.minimum.at(nearest, which, q[:, 2])
    out[idx] = q[:, 2] > nearest[which] + depth_margin
    return out


def surface_beyond(points: np.ndarray, normals: np.ndarray, scene_pts: np.ndarray,
                   scene_normals: np.ndarray, inlier: float, radius: float,
                   max_angle: float = 25.0, max_offset: float = 0.008) -> int:
    """Scene points that continue the posed model's surface past its outline: within
    ``radius`` of a model point (camera frame, (M, 3), normals (M, 3)) but not within
    ``inlier``, with a normal within ``max_angle`` degrees of that model point's and
    within ``max_offset`` of its tangent plane. A part posed on a larger face of another
    one has the face going on all around it; a part really there has its edges (Aldoma
    et al. 2012's clutter cue). Each scene point in the model's box grown by ``radius``
    looks for its nearest model point in a grid of them (``grid.py``)."""
    if not len(points) or not len(scene_pts):
        return 0
    low, high = points.min(0) - radius, points.max(0) + radius
    near_box = np.flatnonzero(((scene_pts >= low) & (scene_pts <= high)).all(1))
    if not len(near_box):
        return 0
    nearest = _nearest_model_points(points, scene_pts[near_box], radius)
    found = nearest >= 0
    dist = np.full(len(near_box), np.inf)
    dist[found] = np.linalg.norm(scene_pts[near_box[found]] - points[nearest[found]], axis=1)
    beyond = found & (dist >= inlier)
    idx, nearest = near_box[beyond], nearest[beyond]
    along = np.einsum("ij,ij->i", scene_normals[idx], normals[nearest]) > \
        np.cos(np.radians(max_angle))
    offset = np.abs(np.einsum("ij,ij->i", scene_pts[idx] - points[nearest],
                              normals[nearest]))
    return int((along & (offset < max_offset)).sum())


def _nearest_model_points(points: np.ndarray, queries: np.ndarray, radius: float
                          ) -> np.ndarray:
    """(Q,) the row of points (M, 3) nearest each query (Q, 3) within ``radius``; −1: none."""
    from cells.recognition.grid import build_grid, nearest_within
    lo, cell, dims, starts, order = build_grid(points, radius)
    partner = np.empty(len(queries), np.int64)
    nearest_within(np.ascontiguousarray(queries, np.float64), points[order], starts, lo, cell,
                   dims, radius, partner)
    return np.where(partner >= 0, order[np.maximum(partner, 0)], -1)


def select(hyps: list[Hypothesis], min_score: float, min_explained: int,
           max_overlap: float, rank: Callable[[Hypothesis], float] | None = None
           ) -> list[Hypothesis]:
    """Greedy choice of consistent hypotheses, best score first (or highest ``rank``):
    of those scoring at least ``min_score`` and explaining at least ``min_explained``
    scene points, each that shares at most ``max_overlap`` of its points with the ones
    chosen before (``distinct``'s first tier)."""
    return distinct([h for h in hyps if not h.score < min_score and h.explained is not None
                     and len(h.explained) >= max(min_explained, 1)], max_overlap,
                    rank=rank)


def distinct(hyps: list[Hypothesis], max_overlap: float, tiers: int = 1,
             rank: Callable[[Hypothesis], float] | None = None) -> list[Hypothesis]:
    """Hypotheses that are not near-duplicates of better ones, in ``tiers`` tiers, the
    first tier first (best score first within each). Taken best score first, a
    hypothesis joins tier k, the first in which at most ``max_overlap`` of its explained
    points are each covered by k or more of the better ones kept (tier 1 is ``select``'s
    choice); past the last tier it is dropped. Coarse poses explain sparse samples of a
    part, so a right pose can find its points covered by the union of a few wrong,
    better-scored ones on the same part: tier 2 gives it a second chance. ``rank``
    orders them instead of the score (highest first).
    """
    known = [h.explained for h in hyps if h.explained is not None and len(h.explained)]
    covered = np.zeros(max((int(e.max()) + 1 for e in known), default=0), np.int32)
    out: list[list[Hypothesis]] = [[] for _ in range(tiers)]
    for h in sorted(hyps, key=lambda h: -(h.score if rank is None else rank(h))):
        if h.explained is None or not len(h.explained):
            continue
        c = covered[h.explained]
        for k in range(tiers):
            if np.count_nonzero(c > k) <= max_overlap * len(h.explained):
                out[k].append(h)
                covered[h.explained] += 1
                break
    return [h for tier in out for h in tier]
