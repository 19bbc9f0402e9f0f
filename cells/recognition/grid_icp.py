"""Point-to-point ICP (Besl & McKay 1992) with the nearest scene point found in a uniform
grid, in one numba pass over all stages of a refinement.

The final refinement of bin picking runs a few hundred short ICPs per frame, each on a
few hundred model points against the scene near the hypothesis. Open3D's
``registration_icp`` builds a KD-tree and point clouds per call; here the scene points are
bucketed once into cells as large as the widest correspondence distance,
and the nearest partner is looked for in the cells the ball of that distance around a
point touches (8 at most). Each iteration
pairs every model point with its nearest scene point within the stage's distance and
takes the rigid motion of least squares between them (Umeyama 1991, without scale), as
Open3D's point-to-point estimation does; an ICP stops early when the share of paired
points and their RMS distance change by less than 1e-6, as Open3D's default criteria.
"""

from __future__ import annotations

import numba
import numpy as np

from cells.recognition.grid import build_grid, nearest_within


def icp_stages(model_pts: np.ndarray, model_normals: np.ndarray, scene_pts: np.ndarray,
               init: np.ndarray, distances: tuple[float, ...], iterations: int,
               stride: int = 1, min_points: int = 10) -> np.ndarray:
    """(4, 4) pose model → camera after up to ``iterations`` point-to-point ICP
    iterations at each correspondence distance of ``distances`` (m, widest first).

    Each stage pairs every ``stride``-th of the model points (M, 3) whose normals
    (M, 3) face the camera (at the origin) under the stage's starting pose: the far side
    of a thin part, never seen, would otherwise be pulled onto the near side. A stage
    with fewer than ``min_points`` of them ends the refinement. scene_pts (N, 3) is the
    scene near the hypothesis, camera frame (the grid spans its bounding box)."""
    if not len(model_pts) or not len(scene_pts) or not distances:
        return np.array(init, float)
    return _icp_stages(np.ascontiguousarray(model_pts, np.float64),
                       np.ascontiguousarray(model_normals, np.float64),
                       np.ascontiguousarray(scene_pts, np.float64),
                       np.array(init, np.float64), np.array(distances, np.float64),
                       int(iterations), int(stride), int(min_points))


@numba.njit(cache=True, nogil=True)
def _icp_stages(points: np.ndarray, normals: np.ndarray, scene: np.ndarray,
                pose: np.ndarray, distances: np.ndarray, iterations: int, stride: int,
                min_points: int) -> np.ndarray:
    # one grid for all stages, cells as large as the widest distance (or larger: grid)
    lo, cell, dims, starts, order = build_grid(scene, distances.max())
    sorted_pts = scene[order]
    for d in distances:
        model = _facing(points, normals, pose, stride)
        if len(model) < min_points:
            break
        moved = np.zeros((len(model), 3), np.float64)
        partner = np.zeros(len(model), np.int64)
        prev_fit, prev_rmse = -1.0, -1.0
        for it in range(iterations + 1):
            r, t = pose[:3, :3], pose[:3, 3]
            for m in range(len(model)):
                for a in range(3):
                    moved[m, a] = (r[a, 0] * model[m, 0] + r[a, 1] * model[m, 1] +
                                   r[a, 2] * model[m, 2] + t[a])
            pairs, sq = nearest_within(moved, sorted_pts, starts, lo, cell, dims, d,
                                       partner)
            fit = pairs / len(model)
            rmse = np.sqrt(sq / pairs) if pairs else 0.0
            if it == iterations or pairs < 3 or (
                    abs(fit - prev_fit) < 1e-6 and abs(rmse - prev_rmse) < 1e-6):
                break
            prev_fit, prev_rmse = fit, rmse
            pose = _matmul4(_umeyama(moved, sorted_pts, partner), pose)
    return pose


@numba.njit(cache=True, nogil=True)
def _facing(points: np.ndarray, normals: np.ndarray, pose: np.ndarray, stride: int
            ) -> np.ndarray:
    """Every ``stride``-th model point whose posed normal faces the camera."""
    r, t = pose[:3, :3], pose[:3, 3]
    keep = np.zeros(len(points), np.int64)  # the facing points' rows, in order
    kept = 0
    for m in range(len(points)):
        dot = 0.0
        for a in range(3):
            p = r[a, 0] * points[m, 0] + r[a, 1] * points[m, 1] + r[a, 2] * points[m, 2]
            nrm = r[a, 0] * normals[m, 0] + r[a, 1] * normals[m, 1] + r[a, 2] * normals[m, 2]
            dot -= nrm * (p + t[a])
        if dot > 0:
            keep[kept] = m
            kept += 1
    out = np.zeros(((kept + stride - 1) // stride, 3), np.float64)
    for k in range(len(out)):
        for a in range(3):
            out[k, a] = points[keep[k * stride], a]
    return out


@numba.njit(cache=True, nogil=True)
def _umeyama(src: np.ndarray, dst: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """(4, 4) rigid motion of least squares taking the paired src points onto their
    partners dst[partner] (pairs with partner −1 left out)."""
    cs, cd = np.zeros(3, np.float64), np.zeros(3, np.float64)
    n = 0
    for m in range(len(src)):
        j = partner[m]
        if j >= 0:
            for a in range(3):
                cs[a] += src[m, a]
                cd[a] += dst[j, a]
            n += 1
    for a in range(3):
        cs[a] /= n
        cd[a] /= n
    cov = np.zeros((3, 3), np.float64)  # Σ (src − cs)(dst − cd)ᵀ
    for m in range(len(src)):
        j = partner[m]
        if j >= 0:
            for a in range(3):
                for b in range(3):
                    cov[a, b] += (src[m, a] - cs[a]) * (dst[j, b] - cd[b])
    rot = _horn_rotation(cov)
    out = np.zeros((4, 4), np.float64)
    out[3, 3] = 1.0
    for a in range(3):
        out[a, 3] = cd[a]
        for b in range(3):
            out[a, b] = rot[a, b]
            out[a, 3] -= rot[a, b] * cs[b]
    return out


@numba.njit(cache=True, nogil=True)
def _matmul4(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b of two 4 × 4 matrices in loops (numba's ``@`` binds BLAS, slow to compile)."""
    out = np.zeros((4, 4), np.float64)
    for i in range(4):
        for j in range(4):
            for k in range(4):
                out[i, j] += a[i, k] * b[k, j]
    return out


@numba.njit(cache=True, nogil=True)
def _horn_rotation(s: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) of least squares for the cross-covariance ``s`` = Σ src dstᵀ
    (centred): the unit quaternion that is the top eigenvector of Horn's 4 × 4 matrix
    (Horn, "Closed-form solution of absolute orientation using unit quaternions", JOSA A
    1987), found by cyclic Jacobi rotations. Always a rotation, never a reflection; no
    LAPACK (numba's SVD takes seconds to compile)."""
    n = np.zeros((4, 4), np.float64)
    n[0, 0] = s[0, 0] + s[1, 1] + s[2, 2]
    n[1, 1] = s[0, 0] - s[1, 1] - s[2, 2]
    n[2, 2] = -s[0, 0] + s[1, 1] - s[2, 2]
    n[3, 3] = -s[0, 0] - s[1, 1] + s[2, 2]
    n[0, 1] = n[1, 0] = s[1, 2] - s[2, 1]
    n[0, 2] = n[2, 0] = s[2, 0] - s[0, 2]
    n[0, 3] = n[3, 0] = s[0, 1] - s[1, 0]
    n[1, 2] = n[2, 1] = s[0, 1] + s[1, 0]
    n[1, 3] = n[3, 1] = s[2, 0] + s[0, 2]
    n[2, 3] = n[3, 2] = s[1, 2] + s[2, 1]
    vec = _jacobi_top_eigenvector(n)
    w, x, y, z = vec[0], vec[1], vec[2], vec[3]
    rot = np.zeros((3, 3), np.float64)
    rot[0, 0] = 1 - 2 * (y * y + z * z)
    rot[0, 1] = 2 * (x * y - w * z)
    rot[0, 2] = 2 * (x * z + w * y)
    rot[1, 0] = 2 * (x * y + w * z)
    rot[1, 1] = 1 - 2 * (x * x + z * z)
    rot[1, 2] = 2 * (y * z - w * x)
    rot[2, 0] = 2 * (x * z - w * y)
    rot[2, 1] = 2 * (y * z + w * x)
    rot[2, 2] = 1 - 2 * (x * x + y * y)
    return rot


@numba.njit(cache=True, nogil=True)
def _jacobi_top_eigenvector(a: np.ndarray) -> np.ndarray:
    """Unit eigenvector (4,) of the largest eigenvalue of a symmetric 4 × 4 matrix, by
    cyclic Jacobi rotations until the off-diagonal vanishes (Golub & Van Loan §8.5)."""
    # (loops and one kind of allocation: numba compiles each numpy overload anew)
    v = np.zeros((4, 4), np.float64)
    copy = np.zeros((4, 4), np.float64)
    for p in range(4):
        v[p, p] = 1.0
        for q in range(4):
            copy[p, q] = a[p, q]
    a = copy
    for _ in range(50):
        off = 0.0
        for p in range(4):
            for q in range(p + 1, 4):
                off += a[p, q] * a[p, q]
        if off <= 1e-30 * (a[0, 0] ** 2 + a[1, 1] ** 2 + a[2, 2] ** 2 + a[3, 3] ** 2) \
                or off == 0.0:
            break
        for p in range(4):
            for q in range(p + 1, 4):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2 * a[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1))
                c = 1 / np.sqrt(t * t + 1)
                sn = t * c
                for k in range(4):  # a ← Jᵀ a J, columns then rows
                    akp, akq = a[k, p], a[k, q]
                    a[k, p], a[k, q] = c * akp - sn * akq, sn * akp + c * akq
                for k in range(4):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k], a[q, k] = c * apk - sn * aqk, sn * apk + c * aqk
                for k in range(4):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p], v[k, q] = c * vkp - sn * vkq, sn * vkp + c * vkq
    best = 0
    for k in range(1, 4):
        if a[k, k] > a[best, best]:
            best = k
    norm = np.sqrt(v[0, best] ** 2 + v[1, best] ** 2 + v[2, best] ** 2 + v[3, best] ** 2)
    out = np.zeros(4, np.float64)
    for k in range(4):
        out[k] = v[k, best] / norm
    return out


KERNELS = (_icp_stages,)  # checked by warmup.cached: compiled with their callees


def warm_up() -> None:
    """Compile the kernels into numba's cache with the types a run uses
    (``warmup.KernelWarmup``): one short refinement of a small synthetic part."""
    from cells.recognition.warmup import synthetic_part
    pts, normals, init = synthetic_part()
    icp_stages(pts, normals, pts + init[:3, 3], init, (0.008, 0.004, 0.0024), 2, 2)
