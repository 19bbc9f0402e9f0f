"""Describe segmented objects: centroid, upright oriented box, and the best primitive.

The box is upright on the support plane (one axis along the plane normal, the others from
the principal axes of the footprint), as ORK's tabletop assumed objects stand. Primitive
fits are least squares with a robust inlier count: plane (SVD), upright cylinder (circle
fit of the footprint, Kåsa 1976), sphere (algebraic fit), box (the oriented box's faces);
the fit quality is the share of points within ``tolerance`` of the surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cells.geometry.fits import fit_circle
from cells.geometry.plane import cross3


@dataclass(eq=False)
class ObjectDescription:
    """One object: its label, point count, centroid (m), upright box (centre, (3, 3) axes as
    rows — height axis first — and extents, m), best primitive, and every primitive's fit
    quality and parameters (recognition compares a model with its own primitive's fit)."""

    label: int
    points: int
    centroid: np.ndarray
    box_center: np.ndarray
    box_axes: np.ndarray
    box_extents: np.ndarray
    primitive: str
    primitive_params: dict[str, Any]
    quality: float
    qualities: dict[str, float] = field(default_factory=dict)
    fits: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __graphkit_box__(self) -> dict[str, Any]:
        """The upright box for viewers: centre, half sizes along its axes, rotation."""
        from scipy.spatial.transform import Rotation
        rot = self.box_axes.T.copy()  # columns: the box's axes in the camera frame
        if np.linalg.det(rot) < 0:
            rot[:, 2] *= -1
        return {"center": self.box_center.tolist(),
                "half_size": (self.box_extents / 2).tolist(),
                "quaternion_xyzw": Rotation.from_matrix(rot).as_quat().tolist(),
                "label": f"{self.label}: {self.primitive}"}

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "points": self.points,
                "centroid": self.centroid.tolist(),
                "box": {"center": self.box_center.tolist(), "axes": self.box_axes.tolist(),
                        "extents": self.box_extents.tolist()},
                "primitive": self.primitive, "primitive_params": self.primitive_params,
                "quality": self.quality, "qualities": self.qualities, "fits": self.fits}


def upright_box(pts: np.ndarray, up: np.ndarray, base_offset: float | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, axes (3, 3) rows [up, major, minor], extents) of points (N, 3). With the
    plane's offset, the box reaches down to the plane (objects stand on it)."""
    up = up / np.linalg.norm(up)
    heights = pts @ up
    flat = pts - np.outer(heights, up)
    centred = flat - flat.mean(axis=0)
    seed_axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    seed_axis = seed_axis - (seed_axis @ up) * up
    seed_axis /= np.linalg.norm(seed_axis)
    major = _min_area_axis(flat, up, seed_axis)
    minor = cross3(up, major)
    axes = np.stack([up, major, minor])
    coords = pts @ axes.T
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    if base_offset is not None:
        lo[0] = min(lo[0], -base_offset)  # plane: up·p + offset = 0
    extents = hi - lo
    centre = ((lo + hi) / 2) @ axes
    return centre, axes, extents


def _min_area_axis(flat: np.ndarray, up: np.ndarray, seed_axis: np.ndarray) -> np.ndarray:
    """Long side of the minimum-area rectangle around the footprint (rotating calipers
    over its convex hull: Freeman & Shapira 1975); the PCA axis if the hull fails."""
    from scipy.spatial import ConvexHull, QhullError
    other = cross3(up, seed_axis)
    uv = np.column_stack([flat @ seed_axis, flat @ other])
    try:
        ring = uv[ConvexHull(uv).vertices]
    except (QhullError, ValueError):
        return seed_axis
    edges = np.roll(ring, -1, axis=0) - ring
    ang = np.arctan2(edges[:, 1], edges[:, 0])
    c, s = np.cos(ang), np.sin(ang)
    u = ring @ np.stack([c, s])  # (K points, K angles)
    v = ring @ np.stack([-s, c])
    du, dv = np.ptp(u, axis=0), np.ptp(v, axis=0)
    best = int(np.argmin(du * dv))
    a = ang[best] if du[best] >= dv[best] else ang[best] + np.pi / 2
    axis = np.cos(a) * seed_axis + np.sin(a) * other
    return axis / np.linalg.norm(axis)


def _fit_plane(pts: np.ndarray, tol: float) -> tuple[dict[str, Any], float]:
    from cells.geometry.plane import smallest_axis
    c, n = smallest_axis(pts)
    q = float((np.abs((pts - c) @ n) < tol).mean())
    return {"normal": n.tolist(), "offset": float(-n @ c)}, q


def _fit_sphere(pts: np.ndarray, tol: float) -> tuple[dict[str, Any], float]:
    a = np.column_stack([2 * pts, np.ones(len(pts))])
    b = (pts ** 2).sum(axis=1)
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    centre = sol[:3]
    r2 = sol[3] + centre @ centre
    if r2 <= 0:
        return {}, 0.0
    r = float(np.sqrt(r2))
    q = float((np.abs(np.linalg.norm(pts - centre, axis=1) - r) < tol).mean())
    return {"center": centre.tolist(), "radius": r}, q


def _fit_cylinder(pts: np.ndarray, axes: np.ndarray, tol: float) -> tuple[dict[str, Any],
                                                                          float]:
    uv = pts @ axes[1:].T
    circle = fit_circle(uv)
    if circle is None:
        return {}, 0.0
    c, r = circle
    radial = np.linalg.norm(uv - c, axis=1)
    side = np.abs(radial - r) < tol
    top = pts @ axes[0]
    cap = np.abs(top - top.max()) < tol  # the visible top disc counts as on the surface
    q = float((side | (cap & (radial < r + tol))).mean())
    centre = c @ axes[1:] + (top.min() + top.max()) / 2 * axes[0]
    return {"center": centre.tolist(), "radius": r, "height": float(np.ptp(top)),
            "axis": axes[0].tolist()}, q


def _fit_box(pts: np.ndarray, centre: np.ndarray, axes: np.ndarray, extents: np.ndarray,
             tol: float) -> tuple[dict[str, Any], float]:
    local = np.abs((pts - centre) @ axes.T) - extents / 2
    q = float((np.abs(local).min(axis=1) < tol).mean())
    return {"center": centre.tolist(), "extents": extents.tolist()}, q


PRIMITIVES = ("plane", "box", "cylinder", "sphere")  # simplest first: ties go left


def describe(pts: np.ndarray, label: int, up: np.ndarray, plane_offset: float | None,
             tol: float = 0.006) -> ObjectDescription:
    """Description of one object from its finite points (N, 3), metres."""
    centroid = pts.mean(axis=0)
    centre, axes, extents = upright_box(pts, up, plane_offset)
    fits = {"plane": _fit_plane(pts, tol), "box": _fit_box(pts, centre, axes, extents, tol),
            "cylinder": _fit_cylinder(pts, axes, tol), "sphere": _fit_sphere(pts, tol)}
    qualities = {k: v[1] for k, v in fits.items()}
    best_q = max(qualities.values())
    best = next(k for k in PRIMITIVES if qualities[k] >= best_q - 0.05)
    return ObjectDescription(label, len(pts), centroid, centre, axes, extents, best,
                             fits[best][0], qualities[best], qualities,
                             {k: v[0] for k, v in fits.items()})
