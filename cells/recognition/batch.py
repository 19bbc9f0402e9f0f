"""Many pose hypotheses of one model at once: point-to-plane ICP steps and a depth-image
score, vectorized over the hypotheses.

Voting proposes hundreds of poses per model, each a few millimetres and degrees off. Scored
as they are, right poses of flat parts look no better than wrong ones; refined one by one
(``refine``) they cost a dozen milliseconds each. Here every hypothesis takes a few
Gauss-Newton steps of point-to-plane ICP (Chen & Medioni 1991, in the small-angle
linearization of Low 2004) on a sparse sample of the model, all in one KD-tree query per
step, and is then scored against the depth image alone.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from cells.types import Intrinsics


def _rotations(w: np.ndarray) -> np.ndarray:
    """(H, 3, 3) rotations of rotation vectors (H, 3) (radians), by Rodrigues' formula."""
    angle = np.linalg.norm(w, axis=1)
    k = w / np.maximum(angle, 1e-12)[:, None]
    cross = np.zeros((len(w), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2] = -k[:, 2], k[:, 1]
    cross[:, 1, 0], cross[:, 1, 2] = k[:, 2], -k[:, 0]
    cross[:, 2, 0], cross[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * cross + (1 - c) * (cross @ cross)


def _moved(rot: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(H, M, 3): points (M, 3) turned by each rotation (H, 3, 3)."""
    return points @ rot.transpose(0, 2, 1)


class ProjectiveAssociation:
    """Scene partners by projection (KinectFusion's association, Newcombe et al. 2011):
    a point's partner is the scene point seen at its pixel, or at the nearest pixel that
    holds one within ``grow`` pixels. One image lookup per point instead of a KD-tree
    query. Coarser than the nearest partner (a jittered pose ends further off), which a
    final ICP takes up.

    points : (N, 3) scene, camera frame (m); the nearest one wins a shared pixel."""

    def __init__(self, points: np.ndarray, intrinsics: Intrinsics, shape: tuple[int, int],
                 grow: int = 2):
        from scipy.ndimage import distance_transform_edt
        self.points, self.intrinsics = points, intrinsics
        ok, u, v = _pixels(points, intrinsics, shape)
        far_first = np.argsort(-points[ok, 2], kind="stable")  # nearer ones written last win
        index = np.full(shape, -1, np.int64)
        index[v[far_first], u[far_first]] = ok[far_first]
        gap, (iy, ix) = distance_transform_edt(index < 0, return_indices=True)
        self.index = np.where(gap <= grow, index[iy, ix], -1)

    def __call__(self, src: np.ndarray, reach: float) -> np.ndarray:
        """(K,) index of the partner of each point (K, 3), −1 where none lies within
        ``reach`` (m)."""
        k = self.intrinsics
        return _projective_partners(np.ascontiguousarray(src, np.float64), self.index,
                                    self.points, float(k.fx), float(k.fy), float(k.cx),
                                    float(k.cy), float(reach))


@numba.njit(cache=True, nogil=True)
def _pixel_of(x: float, y: float, z: float, fx: float, fy: float, cx: float, cy: float,
              rows: int, cols: int) -> tuple[int, int]:
    """(column, row) of the nearest pixel of a camera-frame point with depth z > 0 (the
    caller's test), or (−1, −1) when it falls outside the image."""
    u = np.rint(fx * x / z + cx)
    v = np.rint(fy * y / z + cy)
    if u < 0 or u >= cols or v < 0 or v >= rows:
        return -1, -1
    return np.int64(u), np.int64(v)


@numba.njit(cache=True, nogil=True)
def _projective_partners(src: np.ndarray, index: np.ndarray, points: np.ndarray,
                         fx: float, fy: float, cx: float, cy: float, reach: float
                         ) -> np.ndarray:
    """``ProjectiveAssociation.__call__``'s work: the scene point at each point's pixel
    (``index``: scene point per pixel, −1 none) when within ``reach``, else −1."""
    rows, cols = index.shape
    out = np.zeros(len(src), np.int64)
    reach2 = reach * reach
    for n in range(len(src)):
        out[n] = -1
        z = src[n, 2]
        if not z > 1e-6:
            continue
        u, v = _pixel_of(src[n, 0], src[n, 1], z, fx, fy, cx, cy, rows, cols)
        if u < 0:
            continue
        j = index[v, u]
        if j < 0:
            continue
        d0, d1, d2 = src[n, 0] - points[j, 0], src[n, 1] - points[j, 1], z - points[j, 2]
        if d0 * d0 + d1 * d1 + d2 * d2 <= reach2:
            out[n] = j
    return out


def batch_icp(poses: np.ndarray, points: np.ndarray, normals: np.ndarray,
              scene_tree: cKDTree, scene_pts: np.ndarray, scene_normals: np.ndarray,
              distances: tuple[float, ...], min_pairs: int = 12,
              min_normal_cos: float = 0.7, workers: int = 1,
              association: ProjectiveAssociation | None = None) -> np.ndarray:
    """(H, 4, 4) poses model → camera after one point-to-plane step per entry of
    ``distances`` (the correspondence distance of that step, m; shrink them).

    points, normals : (M, 3) model sample. Only model points facing the camera pair up,
    with their nearest scene point within the distance (or with ``association``, the
    projective partner) whose normal agrees (cosine above ``min_normal_cos``). A
    hypothesis with fewer than ``min_pairs`` pairs in a step keeps its pose for that
    step. ``workers``: threads of the KD-tree queries."""
    poses = np.array(poses, dtype=float, copy=True)
    h, m = len(poses), len(points)
    if not h or not m:
        return poses
    for reach in distances:
        rot, shift = poses[:, :3, :3], poses[:, :3, 3]
        src = _moved(rot, points) + shift[:, None]
        src_n = _moved(rot, normals)
        if association is not None:
            idx = association(src.reshape(-1, 3), reach).reshape(h, m)
        else:
            dist, idx = scene_tree.query(src.reshape(-1, 3), distance_upper_bound=reach,
                                         workers=workers)
            idx = np.where(np.isfinite(dist), idx, -1).reshape(h, m)
        lhs, rhs, pairs = _normal_equations(src, src_n, idx, scene_pts, scene_normals,
                                            min_normal_cos)
        lhs += 1e-9 * np.eye(6)
        enough = pairs >= min_pairs
        step = np.zeros((h, 6))
        step[enough] = np.linalg.solve(lhs[enough], rhs[enough][..., None])[..., 0]
        turn = _rotations(step[:, :3])
        poses[:, :3, :3] = turn @ rot
        poses[:, :3, 3] = np.einsum("hij,hj->hi", turn, shift) + step[:, 3:]
    return poses


@numba.njit(cache=True, nogil=True)
def _normal_equations(src: np.ndarray, src_n: np.ndarray, idx: np.ndarray,
                      scene_pts: np.ndarray, scene_normals: np.ndarray,
                      min_normal_cos: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point-to-plane Gauss-Newton normal equations per hypothesis: JᵀJ (H, 6, 6), −Jᵀr
    (H, 6) and the pair count (H,), with J = [s × n_t, n_t] and r = (s − t)·n_t over the
    model points s (src (H, M, 3), normals src_n) facing the camera whose scene partner
    t = scene_pts[idx] (idx −1: none within reach) has a normal n_t agreeing (cosine above
    ``min_normal_cos``). Accumulated in place: the (H, M, 6) Jacobians never exist."""
    h, m = idx.shape
    lhs = np.zeros((h, 6, 6), np.float64)
    rhs = np.zeros((h, 6), np.float64)
    pairs = np.zeros(h, np.int64)
    jac = np.zeros(6, np.float64)
    for a in range(h):
        for b in range(m):
            k = idx[a, b]
            if k < 0:
                continue
            s, sn = src[a, b], src_n[a, b]
            if sn[0] * s[0] + sn[1] * s[1] + sn[2] * s[2] >= 0:
                continue
            t, tn = scene_pts[k], scene_normals[k]
            if tn[0] * sn[0] + tn[1] * sn[1] + tn[2] * sn[2] <= min_normal_cos:
                continue
            r = (s[0] - t[0]) * tn[0] + (s[1] - t[1]) * tn[1] + (s[2] - t[2]) * tn[2]
            jac[0] = s[1] * tn[2] - s[2] * tn[1]
            jac[1] = s[2] * tn[0] - s[0] * tn[2]
            jac[2] = s[0] * tn[1] - s[1] * tn[0]
            jac[3], jac[4], jac[5] = tn[0], tn[1], tn[2]
            for i in range(6):
                rhs[a, i] -= jac[i] * r
                for j in range(6):
                    lhs[a, i, j] += jac[i] * jac[j]
            pairs[a] += 1
    return lhs, rhs, pairs


def image_scores(poses: np.ndarray, points: np.ndarray, normals: np.ndarray,
                 depth: np.ndarray, intrinsics: Intrinsics, inlier: float,
                 conflict_weight: float, scene_mask: np.ndarray | None = None,
                 self_occlusion: bool = True, block: int = 3,
                 depth_margin: float = 0.01) -> tuple[np.ndarray, list[np.ndarray]]:
    """Score (H,) of each pose (H, 4, 4) and the flat indices of the depth pixels it
    explains (sorted, unique), from the depth image (H_img, W_img, metres) alone: the
    model points (M, 3) facing the camera are projected; one whose pixel's depth is
    within ``inlier`` is explained (when ``scene_mask``, bool (H_img, W_img), holds that
    pixel: the floor and the outliers removed from the scene explain nothing), one the
    sensor saw through (depth farther by more) is a conflict.
    score = (explained − conflict_weight · conflicts) / facing points, as
    ``verify.score_hypothesis`` without its KD-tree. With ``self_occlusion``, facing
    points the posed model hides itself (farther by ``depth_margin`` than its nearest
    point in the same ``block`` × ``block`` pixels) leave the count, as
    ``verify.hidden_by_itself``. One numba pass per pose (a few microseconds each)."""
    mask = (scene_mask if scene_mask is not None else np.ones((1, 1), bool)).reshape(-1)
    k = intrinsics
    score, first, pixels = _image_scores(
        np.ascontiguousarray(poses, np.float64), np.ascontiguousarray(points, np.float64),
        np.ascontiguousarray(normals, np.float64), np.ascontiguousarray(depth, np.float64),
        float(k.fx), float(k.fy), float(k.cx), float(k.cy), float(inlier),
        float(conflict_weight), mask, scene_mask is not None, bool(self_occlusion),
        int(block), float(depth_margin))
    # each pose's pixels sorted, all at once: by (pose, pixel) over the flat array
    owner = np.repeat(np.arange(len(poses), dtype=np.int64), np.diff(first))
    pixels = np.sort(owner * depth.size + pixels) - owner * depth.size
    return score, [pixels[first[h]:first[h + 1]] for h in range(len(poses))]


@numba.njit(cache=True, nogil=True)
def _image_scores(poses: np.ndarray, points: np.ndarray, normals: np.ndarray,
                  depth: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                  inlier: float, conflict_weight: float, mask: np.ndarray,
                  use_mask: bool, self_occlusion: bool, block: int, depth_margin: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``image_scores``' work: scores (H,), and the explained pixels of pose h as
    ``pixels[first[h]:first[h + 1]]`` (each once, unsorted: a pixel mark does the
    dedupe; numba's sort would take seconds to compile)."""
    n_poses, n_pts = len(poses), len(points)
    rows, cols = depth.shape
    flat_depth = depth.reshape(-1)
    blocks = -(-cols // block)
    # (one kind of allocation: numba compiles each numpy overload anew)
    nearest = np.zeros(blocks * (-(-rows // block)), np.float64)
    for c in range(len(nearest)):
        nearest[c] = np.inf
    z = np.zeros(n_pts, np.float64)
    pixel = np.zeros(n_pts, np.int64)
    cell = np.zeros(n_pts, np.int64)
    inside = np.zeros(n_pts, np.bool_)
    score = np.zeros(n_poses, np.float64)
    first = np.zeros(n_poses + 1, np.int64)
    pixels = np.zeros(n_poses * n_pts, np.int64)
    hit = np.zeros(n_pts, np.int64)
    marked = np.zeros(rows * cols, np.bool_)
    for h in range(n_poses):
        r = poses[h]
        facing = 0
        for m in range(n_pts):
            x, y, w = points[m, 0], points[m, 1], points[m, 2]
            px = r[0, 0] * x + r[0, 1] * y + r[0, 2] * w + r[0, 3]
            py = r[1, 0] * x + r[1, 1] * y + r[1, 2] * w + r[1, 3]
            pz = r[2, 0] * x + r[2, 1] * y + r[2, 2] * w + r[2, 3]
            nx, ny, nz = normals[m, 0], normals[m, 1], normals[m, 2]
            dot = ((r[0, 0] * nx + r[0, 1] * ny + r[0, 2] * nz) * px +
                   (r[1, 0] * nx + r[1, 1] * ny + r[1, 2] * nz) * py +
                   (r[2, 0] * nx + r[2, 1] * ny + r[2, 2] * nz) * pz)
            inside[m] = False
            if not dot < 0:
                continue
            facing += 1
            if not pz > 0:
                continue
            iu, iv = _pixel_of(px, py, pz, fx, fy, cx, cy, rows, cols)
            if iu < 0:
                continue
            inside[m] = True
            z[m] = pz
            pixel[m] = iv * cols + iu
            cell[m] = (iv // block) * blocks + iu // block
            nearest[cell[m]] = min(nearest[cell[m]], pz)
        explained = conflicts = n_hit = 0
        for m in range(n_pts):
            if not inside[m]:
                continue
            if self_occlusion and z[m] > nearest[cell[m]] + depth_margin:
                facing -= 1  # hidden by the pose itself: not the sensor's to see
                continue
            seen = flat_depth[pixel[m]]
            if abs(seen - z[m]) < inlier and (not use_mask or mask[pixel[m]]):
                if not marked[pixel[m]]:
                    marked[pixel[m]] = True
                    hit[n_hit] = pixel[m]
                    n_hit += 1
                explained += 1
            elif seen > z[m] + inlier:
                conflicts += 1
        for m in range(n_pts):
            if inside[m]:
                nearest[cell[m]] = np.inf
        score[h] = (explained - conflict_weight * conflicts) / max(facing, 1)
        first[h + 1] = first[h] + n_hit
        for k in range(n_hit):
            pixels[first[h] + k] = hit[k]
            marked[hit[k]] = False
    return score, first, pixels[:first[n_poses]]


def scene_mask(points: np.ndarray, intrinsics: Intrinsics, shape: tuple[int, int],
               grow: int = 1) -> np.ndarray:
    """bool (rows, cols): the pixels the scene points (N, 3), camera frame, project to,
    grown by ``grow`` pixels (a voxelized cloud is sparser than the pixels)."""
    from scipy.ndimage import binary_dilation
    mask = np.zeros(shape, bool)
    _, u, v = _pixels(points, intrinsics, shape)
    mask[v, u] = True
    return binary_dilation(mask, iterations=grow) if grow else mask


def _pixels(points: np.ndarray, intrinsics: Intrinsics, shape: tuple[int, int]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indices, u, v): the points (N, 3), camera frame, in front of the camera whose
    nearest pixel (u column, v row) lies in an image of ``shape``, and those pixels."""
    z = points[:, 2]
    ok = np.flatnonzero(z > 1e-6)
    u = np.round(intrinsics.fx * points[ok, 0] / z[ok] + intrinsics.cx).astype(np.int64)
    v = np.round(intrinsics.fy * points[ok, 1] / z[ok] + intrinsics.cy).astype(np.int64)
    inside = (u >= 0) & (u < shape[1]) & (v >= 0) & (v < shape[0])
    return ok[inside], u[inside], v[inside]


KERNELS = (_image_scores, _normal_equations, _projective_partners)


def warm_up() -> None:
    """Compile the kernels into numba's cache with the types a run uses
    (``warmup.KernelWarmup``): scores and projective steps of two poses of a small
    synthetic part in front of a synthetic depth image."""
    from cells.recognition.warmup import SMALL_CAMERA, synthetic_part
    intr = Intrinsics(*SMALL_CAMERA)
    pts, normals, pose = synthetic_part()
    poses = np.stack([pose, pose])
    scene = pts + pose[:3, 3]
    depth = np.ones((48, 64), np.float32)
    mask = scene_mask(scene, intr, depth.shape)
    image_scores(poses, pts, normals, depth, intr, 0.01, 1.0, mask, True)
    batch_icp(poses, pts, normals, cKDTree(scene), scene, normals, (0.012, 0.003),
              association=ProjectiveAssociation(scene, intr, depth.shape))
