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
        moved = np.empty_like(model)
        partner = np.empty(len(model), np.int64)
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
            pose = _umeyama(moved, sorted_pts, partner) @ pose
    return pose


@numba.njit(cache=True, nogil=True)
def _facing(points: np.ndarray, normals: np.ndarray, pose: np.ndarray, stride: int
            ) -> np.ndarray:
    """Every ``stride``-th model point whose posed normal faces the camera."""
    r, t = pose[:3, :3], pose[:3, 3]
    keep = np.zeros(len(points), np.bool_)
    for m in range(len(points)):
        dot = 0.0
        for a in range(3):
            p = r[a, 0] * points[m, 0] + r[a, 1] * points[m, 1] + r[a, 2] * points[m, 2]
            nrm = r[a, 0] * normals[m, 0] + r[a, 1] * normals[m, 1] + r[a, 2] * normals[m, 2]
            dot -= nrm * (p + t[a])
        keep[m] = dot > 0
    return points[np.flatnonzero(keep)[::stride]]


@numba.njit(cache=True, nogil=True)
def _umeyama(src: np.ndarray, dst: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """(4, 4) rigid motion of least squares taking the paired src points onto their
    partners dst[partner] (pairs with partner −1 left out)."""
    cs, cd = np.zeros(3), np.zeros(3)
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
    cov = np.zeros((3, 3))
    for m in range(len(src)):
        j = partner[m]
        if j >= 0:
            for a in range(3):
                for b in range(3):
                    cov[a, b] += (dst[j, a] - cd[a]) * (src[m, b] - cs[b])
    u, _, vt = np.linalg.svd(cov)
    fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        fix[2, 2] = -1.0
    rot = u @ fix @ vt
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = cd - rot @ cs
    return out
