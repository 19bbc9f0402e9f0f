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

import numba
import numpy as np

from cells.recognition.grid import PointGrid, build_grid, cells_of_box, nearest_within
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


SELF_BLOCK, SELF_MARGIN = 3, 0.01  # hidden_by_itself's z-buffer: pixels, metres
CLUTTER_ANGLE, CLUTTER_OFFSET = 25.0, 0.008  # surface_beyond's: degrees, metres
NO_IMAGE = np.zeros((0, 0))
NO_NORMALS = np.zeros((0, 3))


def score_hypothesis(h: Hypothesis, model_pts: np.ndarray, model_normals: np.ndarray,
                     scene: PointGrid, depth: np.ndarray | None,
                     intrinsics: Intrinsics | None, inlier: float,
                     conflict_weight: float, scene_normals: np.ndarray | None = None,
                     clutter_weight: float = 0.0, clutter_radius: float = 0.015,
                     clutter_from: float = -np.inf, self_occlusion: bool = False
                     ) -> Hypothesis:
    """``h`` verified (its score, explained scene points, visible, conflicting and
    clutter counts set; returned): the model points (M, 3) with normals (M, 3) posed by
    ``h.pose`` against the scene points of ``scene`` (a grid for searches of at least
    ``inlier``, m) and, when given, the depth image (rows, cols; m) of the camera
    ``intrinsics``. With ``self_occlusion``, the facing points the posed model hides
    itself leave the count (``hidden_by_itself``); with ``clutter_weight`` and
    ``scene_normals`` (N, 3), scene points continuing the surface past its outline
    (``surface_beyond``) lower a score of at least ``clutter_from``. One numba pass
    (``_verify``) that releases the GIL."""
    if inlier > scene.radius:
        raise ValueError(f"verification at {inlier} m in a scene grid for "
                         f"{scene.radius} m")
    image = depth is not None and intrinsics is not None
    clutter = clutter_weight > 0 and scene_normals is not None
    k = intrinsics if intrinsics is not None else Intrinsics(0, 0, 1.0, 1.0, 0.0, 0.0)
    score, visible, conflicts, beyond, explained = _verify(
        np.ascontiguousarray(model_pts, np.float64),
        np.ascontiguousarray(model_normals, np.float64),
        np.ascontiguousarray(h.pose, np.float64),
        np.ascontiguousarray(depth, np.float64) if image else NO_IMAGE, image,
        float(k.fx), float(k.fy), float(k.cx), float(k.cy), int(k.width), int(k.height),
        bool(self_occlusion and intrinsics is not None), float(inlier),
        float(conflict_weight), scene.sorted, scene.order, scene.starts, scene.lo,
        scene.cell, scene.dims,
        np.ascontiguousarray(scene_normals, np.float64) if clutter else NO_NORMALS,
        clutter, float(clutter_weight), float(clutter_radius), float(clutter_from))
    h.score, h.visible, h.conflicts, h.clutter = float(score), int(visible), \
        int(conflicts), int(beyond)
    h.explained = explained
    return h


@numba.njit(cache=True, nogil=True)
def _verify(points: np.ndarray, normals: np.ndarray, pose: np.ndarray,
            depth: np.ndarray, image: bool, fx: float, fy: float, cx: float, cy: float,
            width: int, height: int, self_occlusion: bool, inlier: float,
            conflict_weight: float, scene: np.ndarray, order: np.ndarray,
            starts: np.ndarray, lo: np.ndarray, cell: float, dims: np.ndarray,
            scene_normals: np.ndarray, clutter: bool, clutter_weight: float,
            clutter_radius: float, clutter_from: float
            ) -> tuple[float, int, int, int, np.ndarray]:
    """``score_hypothesis``' work: (score, visible, conflicts, clutter, the explained
    scene points' rows, sorted). ``scene`` is the grid's points in cell order."""
    n = len(points)
    p = np.zeros((n, 3), np.float64)
    nrm = np.zeros((n, 3), np.float64)
    facing = np.zeros(n, np.bool_)
    for m in range(n):
        dot = 0.0
        for a in range(3):
            p[m, a] = (pose[a, 0] * points[m, 0] + pose[a, 1] * points[m, 1] +
                       pose[a, 2] * points[m, 2] + pose[a, 3])
            nrm[m, a] = (pose[a, 0] * normals[m, 0] + pose[a, 1] * normals[m, 1] +
                         pose[a, 2] * normals[m, 2])
            dot -= nrm[m, a] * p[m, a]
        facing[m] = dot > 0
    if self_occlusion:
        _hide_own(p, facing, fx, fy, cx, cy, width, height, SELF_BLOCK, SELF_MARGIN)
    rows = np.zeros(n, np.int64)  # the facing points' rows
    f = 0
    for m in range(n):
        if facing[m]:
            rows[f] = m
            f += 1
    partner = np.zeros(f, np.int64)
    seen_pts = np.zeros((f, 3), np.float64)
    for k in range(f):
        for a in range(3):
            seen_pts[k, a] = p[rows[k], a]
    nearest_within(seen_pts, scene, starts, lo, cell, dims, inlier, partner)
    marked = np.zeros(len(scene), np.bool_)
    explained = visible = conflicts = 0
    first, last = len(scene), -1
    for k in range(f):
        x, y, z = seen_pts[k, 0], seen_pts[k, 1], seen_pts[k, 2]
        occluded = conflict = False
        if image and z > 0:
            u = np.rint(fx * x / z + cx)
            v = np.rint(fy * y / z + cy)
            if 0 <= u < depth.shape[1] and 0 <= v < depth.shape[0]:
                seen = depth[np.int64(v), np.int64(u)]
                if np.isfinite(seen):
                    occluded = seen < z - inlier
                    conflict = seen > z + inlier
        if occluded:
            continue
        visible += 1
        if partner[k] >= 0:
            j = order[partner[k]]
            marked[j] = True
            first, last = min(first, j), max(last, j)
            explained += 1
        elif conflict:
            conflicts += 1
    hits = np.zeros(max(last - first + 1, 0), np.int64)
    count = 0
    for j in range(first, last + 1):
        if marked[j]:
            hits[count] = j
            count += 1
    score = (explained - conflict_weight * conflicts) / max(f, 1)
    beyond = 0
    if clutter and f and score >= clutter_from:
        facing_nrm = np.zeros((f, 3), np.float64)
        for k in range(f):
            for a in range(3):
                facing_nrm[k, a] = nrm[rows[k], a]
        beyond = _surface_beyond(seen_pts, facing_nrm, scene, order, starts, lo, cell,
                                 dims, scene_normals, inlier, clutter_radius,
                                 np.cos(np.radians(CLUTTER_ANGLE)), CLUTTER_OFFSET)
        score -= clutter_weight * beyond / f
    return score, visible, conflicts, beyond, hits[:count]


@numba.njit(cache=True, nogil=True)
def _hide_own(points: np.ndarray, facing: np.ndarray, fx: float, fy: float, cx: float,
              cy: float, width: int, height: int, block: int, margin: float) -> None:
    """``hidden_by_itself``'s work: the facing points (camera frame) farther by
    ``margin`` than the nearest facing point in their ``block`` × ``block`` pixels are
    set not facing."""
    n = len(points)
    cols = -(-width // block)
    nearest = np.zeros(cols * (-(-height // block)), np.float64)
    for c in range(len(nearest)):
        nearest[c] = np.inf
    cell = np.zeros(n, np.int64)
    for m in range(n):
        cell[m] = -1
        z = points[m, 2]
        if not (facing[m] and z > 1e-3):
            continue
        u = np.floor(fx * points[m, 0] / z + cx)
        v = np.floor(fy * points[m, 1] / z + cy)
        if 0 <= u < width and 0 <= v < height:
            cell[m] = (np.int64(v) // block) * cols + np.int64(u) // block
            nearest[cell[m]] = min(nearest[cell[m]], z)
    for m in range(n):
        if cell[m] >= 0 and points[m, 2] > nearest[cell[m]] + margin:
            facing[m] = False


def hidden_by_itself(points: np.ndarray, facing: np.ndarray, intrinsics: Intrinsics,
                     block: int = SELF_BLOCK, depth_margin: float = SELF_MARGIN
                     ) -> np.ndarray:
    """bool (M,): camera-facing model points (camera frame, m) that the posed model hides
    itself — a z-buffer over blocks of ``block`` pixels (the model's samples are sparser
    than pixels); farther than the block's nearest by ``depth_margin``. The flange of a
    bracket hides part of its plate: those points are not the sensor's to see."""
    k = intrinsics
    keep = np.array(facing, np.bool_)
    _hide_own(np.ascontiguousarray(points, np.float64), keep, float(k.fx), float(k.fy),
              float(k.cx), float(k.cy), int(k.width), int(k.height), int(block),
              float(depth_margin))
    return np.asarray(facing, bool) & ~keep


@numba.njit(cache=True, nogil=True)
def _surface_beyond(points: np.ndarray, normals: np.ndarray, scene: np.ndarray,
                    order: np.ndarray, starts: np.ndarray, lo: np.ndarray, cell: float,
                    dims: np.ndarray, scene_normals: np.ndarray, inlier: float,
                    radius: float, min_cos: float, max_offset: float) -> int:
    """``surface_beyond``'s work; ``scene`` the grid's points in cell order (rows of
    ``scene_normals`` through ``order``)."""
    if not len(points) or not len(scene):
        return 0
    low = np.zeros(3, np.float64)
    high = np.zeros(3, np.float64)
    for a in range(3):
        low[a], high[a] = points[0, a], points[0, a]
        for m in range(1, len(points)):
            low[a] = min(low[a], points[m, a])
            high[a] = max(high[a], points[m, a])
        low[a] -= radius
        high[a] += radius
    m_lo, m_cell, m_dims, m_starts, m_order = build_grid(points, radius)
    m_sorted = np.zeros((len(points), 3), np.float64)
    for m in range(len(points)):
        for a in range(3):
            m_sorted[m, a] = points[m_order[m], a]
    query = np.zeros((1, 3), np.float64)
    partner = np.zeros(1, np.int64)
    count = 0
    i0, i1, j0, j1, k0, k1 = cells_of_box(low, high, lo, cell, dims)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for k in range(k0, k1 + 1):
                c = (i * dims[1] + j) * dims[2] + k
                for o in range(starts[c], starts[c + 1]):
                    s0, s1, s2 = scene[o, 0], scene[o, 1], scene[o, 2]
                    if not (low[0] <= s0 <= high[0] and low[1] <= s1 <= high[1] and
                            low[2] <= s2 <= high[2]):
                        continue
                    query[0, 0], query[0, 1], query[0, 2] = s0, s1, s2
                    nearest_within(query, m_sorted, m_starts, m_lo, m_cell, m_dims,
                                   radius, partner)
                    if partner[0] < 0:
                        continue
                    q = m_order[partner[0]]
                    d0 = s0 - points[q, 0]
                    d1 = s1 - points[q, 1]
                    d2 = s2 - points[q, 2]
                    if np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) < inlier:
                        continue
                    sn = scene_normals[order[o]]
                    along = (sn[0] * normals[q, 0] + sn[1] * normals[q, 1] +
                             sn[2] * normals[q, 2])
                    offset = abs(d0 * normals[q, 0] + d1 * normals[q, 1] +
                                 d2 * normals[q, 2])
                    if along > min_cos and offset < max_offset:
                        count += 1
    return count


def surface_beyond(points: np.ndarray, normals: np.ndarray, scene_pts: np.ndarray,
                   scene_normals: np.ndarray, inlier: float, radius: float) -> int:
    """Scene points (N, 3; normals (N, 3)) that continue the posed model's surface past
    its outline: within ``radius`` of a model point (camera frame, (M, 3), normals
    (M, 3)) but not within ``inlier``, with a normal within ``CLUTTER_ANGLE`` degrees of
    that model point's and within ``CLUTTER_OFFSET`` of its tangent plane. A part posed
    on a larger face of another one has the face going on all around it; a part really
    there has its edges (Aldoma et al. 2012's clutter cue). Each scene point in the
    model's box grown by ``radius`` looks for its nearest model point in a grid of them
    (``grid.py``)."""
    scene = PointGrid(scene_pts, radius)
    return int(_surface_beyond(
        np.ascontiguousarray(points, np.float64), np.ascontiguousarray(normals, np.float64),
        scene.sorted, scene.order, scene.starts, scene.lo, scene.cell, scene.dims,
        np.ascontiguousarray(scene_normals, np.float64), float(inlier), float(radius),
        np.cos(np.radians(CLUTTER_ANGLE)), CLUTTER_OFFSET))


KERNELS = (_verify,)  # checked by warmup.cached: compiled with their callees


def warm_up() -> None:
    """Compile the kernels into numba's cache with the types a run uses
    (``warmup.KernelWarmup``): a small synthetic part verified against a synthetic
    depth image, with self-occlusion and the clutter cue."""
    from cells.recognition.warmup import SMALL_CAMERA, synthetic_part
    pts, normals, pose = synthetic_part()
    score_hypothesis(Hypothesis("warm-up", pose), pts, normals,
                     PointGrid(pts + pose[:3, 3], 0.01), np.ones((48, 64), np.float32),
                     Intrinsics(*SMALL_CAMERA), 0.005, 1.0, normals, 2.0,
                     self_occlusion=True)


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
