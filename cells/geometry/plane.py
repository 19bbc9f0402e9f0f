"""Support-plane detection: RANSAC with an axis constraint, largest such plane wins.

Candidate planes come from random point triples (all hypotheses scored at once with numpy);
only those whose normal lies within ``max_angle`` of the ``up`` direction count, and the
one with most inliers on a sample of the cloud wins; it is then refitted by least squares
(SVD) to all its inliers. Reference: Fischler & Bolles, "Random Sample Consensus", CACM
1981; the axis constraint is PCL's SACMODEL_PERPENDICULAR_PLANE idea.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(eq=False)
class Plane:
    """A plane n·p + d = 0 with unit normal ``n`` pointing to the camera side (metres).

    inliers : bool mask of the cloud's leading shape; hull : (K, 3) convex hull of the
    inliers on the plane (metres, camera frame), in order.
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray
    hull: np.ndarray

    @property
    def coefficients(self) -> np.ndarray:
        return np.append(self.normal, self.offset)

    def __graphkit_rerun__(self, rr: Any) -> list[tuple[str, Any]]:
        """The hull as a closed line strip (viewers)."""
        loop = np.vstack([self.hull, self.hull[:1]]) if len(self.hull) else self.hull
        return [("", rr.LineStrips3D([loop], colors=[[120, 120, 255]]))]

    def __graphkit_foxglove__(self, fm: Any) -> Any:
        loop = np.vstack([self.hull, self.hull[:1]]) if len(self.hull) else self.hull
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.01,
                                points=[fm.Point3(x=float(x), y=float(y), z=float(z))
                                        for x, y, z in loop],
                                color=fm.Color(r=0.5, g=0.5, b=1.0, a=1.0))
        return fm.SceneUpdate(entities=[fm.SceneEntity(frame_id="camera", id="plane",
                                                       lines=[line])])

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of points (..., 3) above the plane (towards the camera), m."""
        return points @ self.normal + np.float32(self.offset)


def smallest_axis(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroid, unit direction of least variance) of points (N, 3), via the 3×3
    covariance (much cheaper than an SVD of the points)."""
    centre = points.mean(axis=0)
    x = points - centre
    _, vecs = np.linalg.eigh(x.T @ x)
    return centre, vecs[:, 0]


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    centre, normal = smallest_axis(points)
    return normal, float(-normal @ centre)


def ransac_plane(points: np.ndarray, up: np.ndarray | None, max_angle_deg: float,
                 threshold: float, iterations: int, rng: np.random.Generator,
                 sample: int = 2000, refine_sample: int = 4000,
                 offset_range: tuple[float, float] | None = None,
                 point_normals: np.ndarray | None = None
                 ) -> tuple[np.ndarray, float] | None:
    """Best (normal, offset) among ``iterations`` hypotheses on finite points (N, 3).

    Normals are oriented towards the camera (origin), so the offset is the camera's
    distance to the plane; ``offset_range`` (metres) bounds it. With ``point_normals``
    (N, 3), hypotheses come from single points with a suitable normal instead of point
    triples. None if no hypothesis satisfies the constraints.
    """
    n = len(points)
    if n < 3:
        return None
    score_pts = np.asarray(points[rng.choice(n, size=min(sample, n), replace=False)],
                           np.float32)
    if point_normals is not None and up is not None:
        # One point and its normal make a hypothesis: draw them among the points whose
        # normal already satisfies the axis constraint (a table seen at a grazing angle
        # may hold a tenth of the points; three random points would rarely all be on it).
        unit_up = np.asarray(up, np.float64) / np.linalg.norm(up)
        cos = point_normals @ unit_up
        ok = np.nan_to_num(cos) >= np.cos(np.deg2rad(max_angle_deg))
        if offset_range is not None:
            # the point itself at a height the surface may have: a floor point whose
            # noisy normal tilts its plane's offset into range is no table
            with np.errstate(invalid="ignore"):
                below = -(points @ unit_up)
            ok &= (below >= offset_range[0]) & (below <= offset_range[1])
        good = np.flatnonzero(ok)
        if len(good) < 3:
            return None
        pick = good[rng.integers(0, len(good), size=iterations)]
        normals = point_normals[pick].astype(np.float64)
        base = points[pick].astype(np.float64)
    else:
        tri = points[rng.integers(0, n, size=(iterations, 3))].astype(np.float64)
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normals, axis=1)
        ok = length > 1e-9
        normals, base = normals[ok] / length[ok, None], tri[ok, 0]
    offsets = -np.einsum("ij,ij->i", normals, base)
    flip = offsets < 0  # camera (origin) on the positive side
    normals[flip] *= -1
    offsets[flip] *= -1
    if up is not None:
        cos = normals @ (np.asarray(up, np.float64) / np.linalg.norm(up))
        keep = cos >= np.cos(np.deg2rad(max_angle_deg))
        normals, offsets = normals[keep], offsets[keep]
    if offset_range is not None:
        keep = (offsets >= offset_range[0]) & (offsets <= offset_range[1])
        normals, offsets = normals[keep], offsets[keep]
    if not len(normals):
        return None
    # scored in float32: millimetres at metres need no more, and it runs faster
    dist = np.abs(score_pts @ normals.T.astype(np.float32) + offsets.astype(np.float32))
    best = int(np.argmax(np.count_nonzero(dist < threshold, axis=0)))
    normal, offset = normals[best], float(offsets[best])
    refine = np.asarray(points if n <= refine_sample else
                        points[rng.choice(n, refine_sample, replace=False)], np.float64)
    for _ in range(2):  # least-squares refinement on the inliers
        inl = np.abs(refine @ normal + offset) < threshold
        if np.count_nonzero(inl) < 3:
            break
        refit, refit_offset = _refit(refine[inl])
        if refit_offset < 0:
            refit, refit_offset = -refit, -refit_offset
        if offset_range is not None and not (
                offset_range[0] <= refit_offset <= offset_range[1]):
            break  # the refit slid onto a surface out of range (a floor under a table)
        normal, offset = refit, refit_offset
    return normal, offset


def plane_hull(points_on_plane: np.ndarray, normal: np.ndarray, offset: float,
               max_points: int = 20000, rng: np.random.Generator | None = None
               ) -> np.ndarray:
    """(K, 3) convex hull, on the plane, of the given inlier points (metres)."""
    from scipy.spatial import ConvexHull, QhullError
    pts = points_on_plane
    if len(pts) > max_points:
        rng = rng or np.random.default_rng(0)
        pts = pts[rng.choice(len(pts), max_points, replace=False)]
    basis = plane_basis(normal)
    uv = pts @ basis.T
    try:
        hull = ConvexHull(uv)
    except (QhullError, ValueError):
        return np.empty((0, 3))
    ring = uv[hull.vertices]
    return (ring @ basis - normal * offset).astype(np.float64)


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes."""
    n = np.asarray(normal, np.float64)
    a = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    u = cross3(n, a)
    u /= np.linalg.norm(u)
    return np.array([u, cross3(n, u)])


def cross3(a: np.ndarray, b: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs 20× more for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def inside_hull(points: np.ndarray, normal: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """bool per point (..., 3): whether its projection on the plane lies in the convex hull.

    O(N log K): each point's angle about the hull's centroid picks the hull edge facing it
    (binary search), then one cross product decides.
    """
    if len(hull) < 3:
        return np.zeros(points.shape[:-1], bool)
    basis = plane_basis(normal)
    ring = hull @ basis.T
    centre = ring.mean(axis=0)
    ang = np.arctan2(ring[:, 1] - centre[1], ring[:, 0] - centre[0])
    order = np.argsort(ang)
    ring, ang = ring[order], ang[order]
    flat = points.reshape(-1, 3)
    finite = np.isfinite(flat).all(axis=1)
    uv = np.where(finite[:, None], flat, 0) @ basis.T - centre
    a = np.arctan2(uv[:, 1], uv[:, 0])
    i = (np.searchsorted(ang, a) - 1) % len(ring)
    j = (i + 1) % len(ring)
    p0, p1 = ring[i] - centre, ring[j] - centre
    cross = (p1[:, 0] - p0[:, 0]) * (uv[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (
        uv[:, 0] - p0[:, 0])
    return ((cross >= 0) & finite).reshape(points.shape[:-1])
