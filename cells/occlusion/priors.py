"""Shape priors for completing a partly seen object: surfaces sampled on primitives and
the candidates fitted to an object's points.

Every candidate is ``(name, params, samples)``: the prior's name (``PRIORS``), its
parameters (JSON-able), and samples (M, 3) of its surface about ``spacing`` apart,
camera frame, metres. ``d`` is the object's ``describe`` (its upright box: axes rows
[up, major, minor]); ``floor`` the support plane's coordinate along "up". The upright
primitives (box, cylinder, sphere) come first; then a cylinder lying on its side, unions
of two boxes (stacked, a cylinder on a box, side by side) and a surface of revolution —
rotational symmetry about the support normal (Thrun & Wegbreit, "Shape from symmetry",
ICCV 2005; Bohg et al., "Mind the gap", ICRA 2011). ``completion`` judges them against
the data.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from cells.geometry.fits import fit_circle

Candidate = tuple[str, dict[str, Any], np.ndarray]
"""(name, params, surface samples (M, 3))."""

PRIORS = ("box", "cylinder", "sphere", "lying_cylinder", "two_boxes", "revolution")
"""The shape priors a completion may take (``two_boxes`` includes a cylinder on a box)."""
PriorName = Literal["box", "cylinder", "sphere", "lying_cylinder", "two_boxes", "revolution"]


def _grid(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """(n, 2) coefficients in [0, 1]² for a parallelogram with edge vectors a, b."""
    na = max(2, int(np.ceil(np.linalg.norm(a) / spacing)) + 1)
    nb = max(2, int(np.ceil(np.linalg.norm(b) / spacing)) + 1)
    s, t = np.meshgrid(np.linspace(0, 1, na), np.linspace(0, 1, nb))
    return np.column_stack([s.ravel(), t.ravel()])


def box_surface(center: np.ndarray, axes: np.ndarray, extents: np.ndarray,
                spacing: float) -> np.ndarray:
    """(N, 3) samples of a box's six faces; axes (3, 3) rows, extents (3,)."""
    half = [axes[i] * extents[i] / 2 for i in range(3)]
    out = []
    for i in range(3):
        j, k = [x for x in range(3) if x != i]
        st = _grid(2 * half[j], 2 * half[k], spacing)
        for sign in (-1, 1):
            corner = center + sign * half[i] - half[j] - half[k]
            out.append(corner + st[:, :1] * 2 * half[j] + st[:, 1:] * 2 * half[k])
    return np.concatenate(out)


def _ring(radius: float, u: np.ndarray, v: np.ndarray, spacing: float, fewest: int
          ) -> np.ndarray:
    """(n, 3) offsets of a circle of ``radius`` in the plane of unit vectors u, v, about
    ``spacing`` apart (at least ``fewest``)."""
    n = max(fewest, int(np.ceil(2 * np.pi * radius / spacing)))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


def cylinder_surface(center: np.ndarray, axis: np.ndarray, radius: float, height: float,
                     spacing: float) -> np.ndarray:
    """(N, 3) samples of a closed cylinder (side and both discs)."""
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    hs = np.linspace(-height / 2, height / 2, max(2, int(np.ceil(height / spacing)) + 1))
    side = center + _ring(radius, u, v, spacing, 8)[None, :, :] + hs[:, None, None] * axis
    discs = []
    for r in np.arange(spacing, radius, spacing):
        circle = _ring(r, u, v, spacing, 6)
        discs += [center + circle + sign * height / 2 * axis for sign in (-1, 1)]
    discs += [center[None] + sign * height / 2 * axis for sign in (-1, 1)]
    return np.concatenate([side.reshape(-1, 3), *discs])


def sphere_surface(center: np.ndarray, radius: float, spacing: float) -> np.ndarray:
    """(N, 3) near-uniform samples of a sphere (Fibonacci lattice)."""
    n = max(20, int(np.ceil(4 * np.pi * radius ** 2 / spacing ** 2)))
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return center + radius * np.column_stack([np.cos(theta) * np.sin(phi),
                                              np.sin(theta) * np.sin(phi), np.cos(phi)])


def refine_circle(uv: np.ndarray, centre: np.ndarray, radius: float, iterations: int = 10,
                  inlier: float = 0.01) -> tuple[np.ndarray, float]:
    """Geometric least-squares circle (Gauss–Newton on |p − c| − r) from a start, points
    farther than ``inlier`` (m) from the current circle left out: the algebraic fit is
    biased on the short, noisy arc a sensor sees of a cylinder."""
    c, r = np.asarray(centre, np.float64), float(radius)
    for _ in range(iterations):
        d = uv - c
        dist = np.linalg.norm(d, axis=1)
        ok = (np.abs(dist - r) < inlier) & (dist > 1e-9)
        if ok.sum() < 5:
            break
        jac = np.column_stack([-d[ok] / dist[ok, None], -np.ones(int(ok.sum()))])
        res = dist[ok] - r
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        c, r = c + step[:2], r + step[2]
        if np.abs(step).max() < 1e-5:
            break
    return c, abs(r)


COMPLEXITY = {"lying_cylinder": 0.05, "two_boxes": 0.05, "box_cylinder": 0.05,
              "revolution": 0.08}
"""What a prior costs in the score beyond its fit (shares of the points): a union or a
symmetry explains more of any point set than one primitive does, so it must explain
clearly more to be taken."""


def lying_cylinder(d: Any, pts: np.ndarray, floor: float, spacing: float
                    ) -> Candidate | None:
    """A cylinder on its side: axis along the footprint's longer horizontal axis, the
    cross-section circle fitted to the points across it and touching the plane."""
    up, a1, a2 = d.box_axes
    ext = d.box_extents
    axis, across = (a1, a2) if ext[1] >= ext[2] else (a2, a1)
    along = pts @ axis
    uv = np.column_stack([pts @ across, pts @ up - floor])
    circle = fit_circle(uv)
    if circle is None or not 0.005 < circle[1] < 0.3:
        return None
    c2, radius = refine_circle(uv, circle[0], circle[1])
    if not 0.005 < radius < 0.3 or abs(c2[1] - radius) > max(0.3 * radius, 0.01):
        return None  # a lying cylinder rests on the plane
    lo, hi = np.percentile(along, [2, 98])
    centre = c2[0] * across + (floor + radius) * up + (lo + hi) / 2 * axis
    params = {"center": centre.tolist(), "axis": axis.tolist(), "radius": radius,
              "length": float(hi - lo)}
    return "lying_cylinder", params, cylinder_surface(centre, axis, radius, float(hi - lo),
                                                      spacing)


def box_of(coords: np.ndarray, axes: np.ndarray, floor: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), extents (3,)) of the box along ``axes`` around ``coords`` (N, 3, the
    points in those axes), faces at the 2nd/98th percentiles (min/max would sit on the
    noise), the bottom at ``floor``."""
    lo, hi = np.percentile(coords, [2, 98], axis=0)
    lo[0] = floor
    return ((lo + hi) / 2) @ axes, hi - lo


def _union(solids: list[Callable[[np.ndarray], np.ndarray]], surfaces: list[np.ndarray]
           ) -> np.ndarray:
    """Samples of a union of solids: each surface's samples outside the other solids
    (each a test ``inside(points (N, 3)) -> bool (N,)``), so no inner wall is added."""
    out = []
    for i, samples in enumerate(surfaces):
        keep = np.ones(len(samples), bool)
        for j, inside in enumerate(solids):
            if j != i:
                keep &= ~inside(samples)
        out.append(samples[keep])
    return np.concatenate(out)


def _inside_box(centre: np.ndarray, axes: np.ndarray, extents: np.ndarray, margin: float
                ) -> Callable[[np.ndarray], np.ndarray]:
    def inside(p: np.ndarray) -> np.ndarray:
        return (np.abs((p - centre) @ axes.T) < extents / 2 - margin).all(axis=1)
    return inside


def _inside_cylinder(centre: np.ndarray, axis: np.ndarray, radius: float, height: float,
                     margin: float) -> Callable[[np.ndarray], np.ndarray]:
    def inside(p: np.ndarray) -> np.ndarray:
        rel = p - centre
        h = rel @ axis
        r = np.linalg.norm(rel - h[:, None] * axis, axis=1)
        return (np.abs(h) < height / 2 - margin) & (r < radius - margin)
    return inside


def two_boxes(d: Any, pts: np.ndarray, floor: float, spacing: float, volume: float
               ) -> Candidate | None:
    """Two boxes whose union is the tightest: split along the upright box's axes (up: a
    block on a block, whose upper part may be a cylinder; across: side by side, an L) at
    the 20th–80th percentiles; taken when the pair fills under 3/4 of the one box."""
    axes = d.box_axes
    coords = pts @ axes.T
    best = None
    for i in range(3):
        for q in range(20, 81, 10):
            t = float(np.percentile(coords[:, i], q))
            low, high = coords[:, i] < t, coords[:, i] >= t
            if low.sum() < 30 or high.sum() < 30:
                continue
            c1, e1 = box_of(coords[low], axes, floor)
            c2, e2 = box_of(coords[high], axes, t if i == 0 else floor)
            if i == 0:
                e1[0] = t - floor  # the lower block up to the split
                c1 = c1 + ((floor + t) / 2 - c1 @ axes[0]) * axes[0]
            total = float(np.prod(e1) + np.prod(e2))
            if best is None or total < best[0]:
                best = (total, i, t, (c1, e1), (c2, e2), high)
    if best is None or best[0] > 0.75 * volume:
        return None
    _, i, t, (c1, e1), (c2, e2), high = best
    margin = spacing / 2
    solids = [_inside_box(c1, axes, e1, margin), _inside_box(c2, axes, e2, margin)]
    surfaces = [box_surface(c1, axes, e1, spacing), box_surface(c2, axes, e2, spacing)]
    params = {"split_axis": i, "lower": {"center": c1.tolist(), "extents": e1.tolist()},
              "upper": {"center": c2.tolist(), "extents": e2.tolist()},
              "axes": axes.tolist()}
    name = "two_boxes"
    if i == 0:  # a cylinder standing on the lower block, when its points are round
        top = pts[high]
        basis = axes[1:]
        uv = top @ basis.T
        circle = fit_circle(uv)
        if circle is not None and circle[1] < min(e2[1], e2[2]):
            cc, r = refine_circle(uv, circle[0], circle[1])
            ring = np.abs(np.linalg.norm(uv - cc, axis=1) - r) < max(0.003, 0.1 * r)
            if ring.mean() > 0.7 and r < 0.3:
                height = float(e2[0])
                centre = cc @ basis + (t + height / 2) * axes[0]
                solids[1] = _inside_cylinder(centre, axes[0], r, height, margin)
                surfaces[1] = cylinder_surface(centre, axes[0], r, height, spacing)
                params["upper"] = {"center": centre.tolist(), "radius": r,
                                   "height": height}
                name = "box_cylinder"
    return name, params, _union(solids, surfaces)


def revolution(d: Any, pts: np.ndarray, floor: float, spacing: float
                ) -> Candidate | None:
    """A surface of revolution about a vertical axis (rotational symmetry about the
    support normal): the axis through the circle fitted to the points' footprint, the
    radius per 5 mm of height the median distance of the points there (bins without
    points take their neighbours'), closed by discs at the top and on the plane."""
    up = d.box_axes[0]
    basis = d.box_axes[1:]
    uv = pts @ basis.T
    circle = fit_circle(uv)
    if circle is None or circle[1] > 0.3:
        return None
    centre2, _ = refine_circle(uv, circle[0], circle[1])
    h = pts @ up - floor
    top = float(np.percentile(h, 98))
    if top < 2 * spacing:
        return None
    r = np.linalg.norm(uv - centre2, axis=1)
    edges = np.arange(0.0, top + spacing, spacing)
    mids = (edges[:-1] + edges[1:]) / 2
    which = np.clip(np.digitize(h, edges) - 1, 0, len(mids) - 1)
    radius = np.full(len(mids), np.nan)
    for k in np.unique(which):
        radius[k] = np.median(r[which == k])
    known = np.isfinite(radius)
    radius = np.interp(mids, mids[known], radius[known])
    if radius.max() > 0.3:
        return None
    axis_at = centre2 @ basis
    rings = []
    for height, rad in zip(mids, radius):
        rings.append(axis_at + (floor + height) * up
                     + _ring(rad, basis[0], basis[1], spacing, 8))
    for height, rad in ((0.0, radius[0]), (top, radius[-1])):  # bottom and top discs
        for rr in np.arange(0.0, rad, spacing):
            rings.append(axis_at + (floor + height) * up
                         + _ring(rr, basis[0], basis[1], spacing, 1))
    params = {"axis_point": (axis_at + floor * up).tolist(), "axis": up.tolist(),
              "radii": np.round(radius, 4).tolist(), "step": spacing}
    return "revolution", params, np.concatenate(rings)


def upright_cylinder(d: Any, pts: np.ndarray, plane_offset: float | None, spacing: float
              ) -> Candidate | None:
    """An upright cylinder on the plane: axis 'up', circle refined on the points."""
    axis = d.box_axes[0]
    u = d.box_axes[1]
    basis = np.stack([u, np.cross(axis, u)])
    uv = pts @ basis.T
    circle = fit_circle(uv)
    if circle is None or circle[1] > 0.5:
        return None
    c2, radius = refine_circle(uv, circle[0], circle[1])
    top = float(np.max(pts @ axis))
    bottom = -plane_offset if plane_offset is not None else float(np.min(pts @ axis))
    centre = c2 @ basis + (top + bottom) / 2 * axis
    params = {"center": centre.tolist(), "axis": axis.tolist(), "radius": radius,
              "height": top - bottom}
    return "cylinder", params, cylinder_surface(centre, axis, radius, top - bottom,
                                                spacing)


def fitted_sphere(pts: np.ndarray, spacing: float) -> Candidate | None:
    a = np.column_stack([2 * pts, np.ones(len(pts))])
    sol = np.linalg.lstsq(a, (pts ** 2).sum(axis=1), rcond=None)[0]
    r2 = sol[3] + sol[:3] @ sol[:3]
    if r2 <= 0 or r2 > 0.25:
        return None
    params = {"center": sol[:3].tolist(), "radius": float(np.sqrt(r2))}
    return "sphere", params, sphere_surface(sol[:3], float(np.sqrt(r2)), spacing)

