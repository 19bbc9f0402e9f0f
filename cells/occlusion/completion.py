"""Completing a partly seen object with a shape prior, where the views allow it.

The object's points are fitted with an upright primitive standing on the support plane
(objects are closed by the table): a box, or a cylinder when that fits better (the
table-top description's fits), or a sphere. Its surface is sampled densely and each sample is checked
against the organized depth image it would project into:

* the sensor saw through it (a farther surface measured there): it is not there — this
  is what keeps fill out from behind true contours;
* the sensor saw it (the measured depth agrees): the observed points already cover it;
* something nearer hides it, or no depth was measured there, or it faces away: hidden —
  these samples are the completion.

This is free-space carving of a primitive prior (as in "visual hull" reasoning): nothing
is added where the data says empty space.

Beyond the upright primitives the candidates are a cylinder lying on its side, unions of
two boxes (stacked — a block on a block, a cylinder on a box — or side by side, an L),
and a symmetry prior for shapes no primitive fits: rotational symmetry about the support
normal, a surface of revolution whose radius per height comes from the seen points
(Thrun & Wegbreit, "Shape from symmetry", ICCV 2005; Bohg et al., "Mind the gap", ICRA
2011). Each candidate is judged by the share of the seen points its surface explains
(within the tolerance or three times the sensor's noise at their depth) and the share of
its samples seen in the image that the sensor saw through (free space). The primitives
come first, as before; only when the chosen one explains under ``good_fit`` of the
points are the others tried, and one is taken when it is contradicted no more and its
score (explained − contradicted) beats the primitive's by its price (``COMPLEXITY``).
When even the best explains under ``min_explained`` of the points, nothing is added
(``primitive: none``): never worse than the seen points. (Mirror symmetry through the
upright box's mid-plane was tried too, on occlusion_wide seeds 1000–1029: all five
objects it was chosen for came out worse, so it is not a candidate.)
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

from cells.geometry.fits import fit_circle
from cells.geometry.plane import Plane
from cells.occlusion.codes import MISSING, OCCLUDED, Boundaries
from cells.sinks.base import FrameFileSink
from cells.sinks.paths import check_prefix
from cells.tabletop.describe import describe
from cells.types import Intrinsics, PointCloud
from graphkit import Cell, Input, Output, Params


@dataclass(eq=False)
class Completion:
    """One object's completion: the added points (M, 3), camera frame, metres; the prior
    (``box``, ``cylinder``, ``sphere``, ``lying_cylinder``, ``two_boxes``,
    ``box_cylinder``, ``revolution``, or ``none`` when nothing was added) and its
    parameters; sample spacing (m) for areas."""

    label: int
    added: np.ndarray
    primitive: str
    params: dict[str, Any]
    spacing: float

    @property
    def added_area(self) -> float:
        """Area of surface added, m² (samples × spacing²)."""
        return float(len(self.added) * self.spacing ** 2)


PRIORS = ("box", "cylinder", "sphere", "lying_cylinder", "two_boxes", "revolution")
"""The shape priors a completion may take (``two_boxes`` includes a cylinder on a box)."""
PriorName = Literal["box", "cylinder", "sphere", "lying_cylinder", "two_boxes", "revolution"]


def pinhole(points: np.ndarray) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of an organized cloud (H, W, 3) (``Intrinsics.from_cloud``)."""
    k = Intrinsics.from_cloud(points)
    return k.fx, k.fy, k.cx, k.cy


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


def hidden_samples(samples: np.ndarray, points: np.ndarray, tolerance: float
                   ) -> np.ndarray:
    """bool per sample (N, 3): not contradicted and not already seen by the organized
    cloud (H, W, 3) — nearer surface or no depth at its pixel, or outside the image."""
    seen, through = observed(samples, points, tolerance)
    return ~(seen | through)


def complete_object(obj_points: np.ndarray, label: int, cloud_points: np.ndarray,
                    up: np.ndarray, plane_offset: float | None, spacing: float = 0.005,
                    tolerance: float = 0.01, link: float = 0.01,
                    max_contradiction: float = 0.3, allowed: np.ndarray | None = None,
                    camera: Intrinsics | None = None, min_explained: float = 0.5,
                    good_fit: float = 0.85, priors: Collection[str] = PRIORS
                    ) -> Completion:
    """The completion of one object from its finite points (N, 3) and the organized cloud
    it was seen in; ``up``·p + ``plane_offset`` = 0 is the support plane. Points apart
    from the object's main body (mixed pixels between it and the background) are left
    out of the fit: the largest cluster of points closer than ``link`` is kept. With
    ``allowed`` (bool (H, W), ``hidden_region``), hidden samples are kept only where they
    project onto an allowed pixel or out of the image. ``camera``: the cloud's intrinsics
    (fitted once per frame by the caller; fitted here when not given). ``priors``: the
    candidates to consider (of ``PRIORS``; ``two_boxes`` includes a cylinder on a box)."""
    camera = camera or Intrinsics.from_cloud(cloud_points)
    from cells.segmentation.clusters import euclidean_clusters
    clusters = euclidean_clusters(obj_points, link, 1)
    if clusters:
        obj_points = obj_points[clusters[0]]
    d = describe(obj_points, label, up, plane_offset)
    coords = obj_points @ d.box_axes.T
    # standing on the plane; without one, on its lowest points
    floor = (-plane_offset if plane_offset is not None
             else float(np.percentile(coords[:, 0], 2)))
    centre, extents = _box_of(coords, d.box_axes, floor)
    single = ("box", {"center": centre.tolist(), "axes": d.box_axes.tolist(),
                      "extents": extents.tolist()},
              box_surface(centre, d.box_axes, extents, spacing))
    primitives = [single] if "box" in priors else []
    if "cylinder" in priors and d.qualities.get("cylinder", 0.0) > 0:
        primitives.append(_cylinder(d, obj_points, plane_offset, spacing))
    if "sphere" in priors and d.qualities.get("sphere", 0.0) > 0:
        primitives.append(_sphere(obj_points, spacing))
    # The best-fitting primitive the depth image does not contradict: a box around a
    # can sticks out in front of it, where the sensor saw the can (or the table) beyond.
    primitives = [c for c in primitives if c is not None]
    primitives.sort(key=lambda c: -d.qualities.get(c[0], 0.0))
    first = None
    for cand in primitives:  # the first one free space allows, else the least contradicted
        j = _judge(cand, obj_points, cloud_points, tolerance, spacing, camera)
        if first is None or j.contradiction < first.contradiction:
            first = j
        if j.contradiction <= max_contradiction:
            first = j
            break
    if first is None or first.explained < good_fit or first.contradiction > max_contradiction:
        # no primitive explains the points well: the unions, the lying cylinder and
        # the symmetries, each taken only when it explains clearly more
        makers = {"lying_cylinder": lambda: _lying_cylinder(d, obj_points, floor, spacing),
                  "two_boxes": lambda: _two_boxes(d, obj_points, floor, spacing,
                                                  float(np.prod(extents))),
                  "revolution": lambda: _revolution(d, obj_points, floor, spacing)}
        for name, make in makers.items():
            cand = make() if name in priors else None
            if cand is None:
                continue
            j = _judge(cand, obj_points, cloud_points, tolerance, spacing, camera)
            if first is None or (j.contradiction <= min(max_contradiction, first.contradiction)
                                 and j.score - COMPLEXITY[cand[0]] > first.score):
                first = j
    if first is None or first.explained < min_explained:
        return Completion(label, np.empty((0, 3)), "none", {}, spacing)
    keep = ~(first.seen | first.through)
    if allowed is not None:
        keep &= ~first.inside | allowed.reshape(-1)[first.pixel]
    primitive, params, samples = first.candidate
    return Completion(label, samples[keep], primitive, params, spacing)


@dataclass(eq=False)
class _Verdict:
    """A candidate (name, params, samples (M, 3)) against the data: the share of the seen
    points its surface explains, the share of its samples seen in the image that the
    sensor saw through (free space), and per sample: seen, seen through, its flat pixel
    and whether it projects into the image (``observe_samples``)."""

    candidate: tuple[str, dict[str, Any], np.ndarray]
    explained: float
    contradiction: float
    seen: np.ndarray
    through: np.ndarray
    pixel: np.ndarray
    inside: np.ndarray

    @property
    def score(self) -> float:
        return self.explained - self.contradiction


def _judge(candidate: tuple[str, dict[str, Any], np.ndarray], pts: np.ndarray,
           cloud_points: np.ndarray, tolerance: float, spacing: float, camera: Intrinsics
           ) -> _Verdict:
    """The candidate's verdict: explained within ``tolerance`` (at least 1.5 sample
    spacings, or the sensor's noise), contradicted by what the sensor saw beyond it."""
    seen, through, pixel, inside = observe_samples(candidate[2], cloud_points, tolerance,
                                                   camera)
    contradiction = float(through.sum() / max(1, int(seen.sum() + through.sum())))
    explained = explained_share(candidate[2], pts, max(tolerance, 1.5 * spacing))
    return _Verdict(candidate, explained, contradiction, seen, through, pixel, inside)


COMPLEXITY = {"lying_cylinder": 0.05, "two_boxes": 0.05, "box_cylinder": 0.05,
              "revolution": 0.08}
"""What a prior costs in the score beyond its fit (shares of the points): a union or a
symmetry explains more of any point set than one primitive does, so it must explain
clearly more to be taken."""


KINECT_SIGMA = 1.425e-3
"""A Kinect's depth noise σ = KINECT_SIGMA · z² (metres; Khoshelham & Elberink 2012)."""


def explained_share(samples: np.ndarray, points: np.ndarray, radius: float) -> float:
    """Share of ``points`` (N, 3) within ``radius`` (m), or three times the sensor's
    depth noise at their depth when that is more, of a candidate's surface samples
    (M, 3): how well the prior explains what was seen."""
    from scipy.spatial import cKDTree
    if not len(samples) or not len(points):
        return 0.0
    d, _ = cKDTree(samples).query(points)
    return float((d <= np.maximum(radius, 3 * KINECT_SIGMA * points[:, 2] ** 2)).mean())


def _lying_cylinder(d: Any, pts: np.ndarray, floor: float, spacing: float
                    ) -> tuple[str, dict[str, Any], np.ndarray] | None:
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


def _box_of(coords: np.ndarray, axes: np.ndarray, floor: float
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


def _two_boxes(d: Any, pts: np.ndarray, floor: float, spacing: float, volume: float
               ) -> tuple[str, dict[str, Any], np.ndarray] | None:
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
            c1, e1 = _box_of(coords[low], axes, floor)
            c2, e2 = _box_of(coords[high], axes, t if i == 0 else floor)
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


def _revolution(d: Any, pts: np.ndarray, floor: float, spacing: float
                ) -> tuple[str, dict[str, Any], np.ndarray] | None:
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


def _cylinder(d: Any, pts: np.ndarray, plane_offset: float | None, spacing: float
              ) -> tuple[str, dict[str, Any], np.ndarray] | None:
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


def _sphere(pts: np.ndarray, spacing: float) -> tuple[str, dict[str, Any], np.ndarray] | None:
    a = np.column_stack([2 * pts, np.ones(len(pts))])
    sol = np.linalg.lstsq(a, (pts ** 2).sum(axis=1), rcond=None)[0]
    r2 = sol[3] + sol[:3] @ sol[:3]
    if r2 <= 0 or r2 > 0.25:
        return None
    params = {"center": sol[:3].tolist(), "radius": float(np.sqrt(r2))}
    return "sphere", params, sphere_surface(sol[:3], float(np.sqrt(r2)), spacing)


def observed(samples: np.ndarray, points: np.ndarray, tolerance: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """(seen, seen_through) bool per sample (N, 3) against the organized cloud."""
    seen, through, _, _ = observe_samples(samples, points, tolerance)
    return seen, through


def observe_samples(samples: np.ndarray, points: np.ndarray, tolerance: float,
                    camera: Intrinsics | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(seen, seen_through, pixel, inside): per sample (N, 3), whether the depth image
    agrees with it or saw beyond it, its flat pixel index and whether it projects into
    the image. ``camera``: the cloud's (fitted from it when not given)."""
    camera = camera or Intrinsics.from_cloud(points)
    pixel, inside = camera.pixel_index(samples)
    z = samples[:, 2]
    measured = np.full(len(samples), np.nan, np.float32)
    measured[inside] = points[..., 2].reshape(-1)[pixel[inside]]
    with np.errstate(invalid="ignore"):
        return (np.abs(measured - z) <= tolerance, measured > z + tolerance, pixel, inside)


def completing_edges(labels: np.ndarray, classes: np.ndarray, label: int,
                     min_run: int = 5) -> np.ndarray:
    """bool (H, W): the boundary pixels of object ``label`` that open completion — its
    **occluded** and **missing** ones, in runs of at least ``min_run`` connected pixels (a
    stray pixel or two of such a class is no evidence of hidden surface)."""
    from scipy import ndimage
    edge = (labels == label) & ((classes == OCCLUDED) | (classes == MISSING))
    runs, n_runs = ndimage.label(edge, structure=np.ones((3, 3), bool))
    if n_runs:
        edge &= (np.bincount(runs.ravel(), minlength=n_runs + 1) >= min_run)[runs]
    return edge


def hidden_region(labels: np.ndarray, classes: np.ndarray, label: int,
                  valid: np.ndarray, min_run: int = 5,
                  edges: np.ndarray | None = None) -> np.ndarray:
    """bool (H, W): where object ``label`` may be completed — its own pixels (its far side
    lies behind them) and the other objects and missing-data regions it goes on behind,
    as its boundary says: the connected regions of other-object or missing pixels beyond
    its ``completing_edges`` (``edges`` when already computed). What lies beyond a true
    contour (the background, the table, an object it stands in front of) is not."""
    from scipy import ndimage
    if edges is None:
        edges = completing_edges(labels, classes, label, min_run)
    own = labels == label
    behind = ~own & (~valid | (labels >= 2))
    seeds = ndimage.binary_dilation(edges) & behind
    regions, n = ndimage.label(behind)
    reached = np.zeros(n + 1, bool)
    reached[np.unique(regions[seeds])] = True
    reached[0] = False
    return own | reached[regions]


def object_points(cloud: PointCloud, labels: np.ndarray, min_points: int
                  ) -> Iterator[tuple[int, np.ndarray]]:
    """(label, finite points (N, 3) float64) of every object (labels ≥ 2) with at least
    ``min_points`` points, in label order."""
    valid = cloud.valid_mask()
    for label in np.unique(labels[labels >= 2]):
        pts = cloud.points[(labels == label) & valid].astype(np.float64)
        if len(pts) >= min_points:
            yield int(label), pts


def summaries_by_label(boundaries: list | None) -> dict[int, dict[str, int]]:
    """ClassifyBoundaries.summary keyed by object label (the label itself left out)."""
    return {b["label"]: {k: v for k, v in b.items() if k != "label"}
            for b in boundaries or []}


def _rounded(params: dict[str, Any]) -> dict[str, Any]:
    """A prior's parameters for JSON: numbers and arrays to 5 decimals, nested parts
    (a union's lower and upper solid) alike."""
    out: dict[str, Any] = {}
    for k, v in params.items():
        if isinstance(v, dict):
            out[k] = _rounded(v)
        elif isinstance(v, int):
            out[k] = v
        else:
            out[k] = np.round(np.asarray(v, np.float64), 5).tolist()
    return out


def _as_dict(c: Completion, boundary: dict[str, int] | None,
             completed: dict[str, int] | None = None) -> dict[str, Any]:
    out = {"label": c.label, "primitive": c.primitive,
           "params": _rounded(c.params),
           "added_points": len(c.added), "added_area_m2": round(c.added_area, 6),
           "boundary_pixels": boundary or {}}
    if completed is not None:
        out["completed_behind"] = completed
    return out


class CompleteObjects(Cell):
    """Each object's hidden surface from an upright primitive standing on the support
    plane, kept only where the depth image does not contradict it (see the module doc)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"),
              Input("plane", Plane | None, "the support plane"),
              Input("boundaries", list, "ClassifyBoundaries.summary, for the report",
                    default=None),
              Input("classes", Boundaries | None, "ClassifyBoundaries.boundaries: when "
                    "given, an object is completed only behind its occluded and missing "
                    "boundaries (and its own far side)", default=None))
    outputs = (Output("completions", list, "Completion per object (added points)"),
               Output("report", list, "per object: prior, added area, boundary pixels per "
                      "class and, with classes, the occluded and missing boundary pixels "
                      "completed behind (completed_behind)"))

    class Params(Params):
        spacing: float = Field(0.005, gt=0, description="Sample spacing on the prior, m.")
        tolerance: float = Field(0.01, gt=0, description="Depth agreement that counts as "
                                 "seen, metres.")
        min_points: int = Field(50, ge=3, description="Objects with fewer points are "
                                "left alone.")
        min_explained: float = Field(0.5, ge=0, le=1, description="A prior must "
                                     "explain this share of the seen points, or nothing "
                                     "is added.")
        good_fit: float = Field(0.85, ge=0, le=1, description="A primitive explaining "
                                "this share is taken; below it the unions, the lying "
                                "cylinder and the surface of revolution compete.")
        priors: list[PriorName] = Field(list(PRIORS), min_length=1, description="The "
                                        "shape priors to consider, to compare them or "
                                        "leave one out.")

    def process(self, cloud: PointCloud, labels: np.ndarray, plane: Plane | None,
                boundaries: list | None, classes: Boundaries | None = None
                ) -> dict[str, Any]:
        if plane is None or not cloud.organized or labels.shape != cloud.shape:
            self.warn("needs an organized cloud, its labels and a support plane: "
                      "nothing completed")
            return {"completions": [], "report": []}
        p = self.params
        by_label = summaries_by_label(boundaries)
        out, report = [], []
        valid = cloud.valid_mask()
        camera = Intrinsics.from_cloud(cloud.points)  # once per frame, not per prior
        for label, pts in object_points(cloud, labels, p.min_points):
            allowed, completed = None, None
            if classes is not None:
                edges = completing_edges(labels, classes.classes, label)
                allowed = hidden_region(labels, classes.classes, label, valid, edges=edges)
                completed = {"occluded": int((edges & (classes.classes == OCCLUDED)).sum()),
                             "missing": int((edges & (classes.classes == MISSING)).sum())}
            c = complete_object(pts, label, cloud.points, plane.normal.astype(np.float64),
                                float(plane.offset), p.spacing, p.tolerance,
                                allowed=allowed, camera=camera,
                                min_explained=p.min_explained, good_fit=p.good_fit,
                                priors=p.priors)
            out.append(c)
            report.append(_as_dict(c, by_label.get(label), completed))
        return {"completions": out, "report": report}


class CompletionWriter(FrameFileSink):
    """Write ``<prefix>NNNNNN_<label>.ply`` per object (its points and the added ones,
    the added coloured red), its repaired mesh when meshes are connected, and
    ``<prefix>NNNNNN.json`` with the report."""

    inputs = (Input("cloud", PointCloud, "organized, camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) object labels"),
              Input("completions", list, "Completion per object"),
              Input("report", list, "per object report"),
              Input("meshes", list, "ObjectMesh per object: written as "
                    "<prefix>NNNNNN_<label>_mesh.ply, holes in the report",
                    default=None))

    class Params(Params):
        prefix: str = Field("repaired/frame_", description="File name prefix in the run "
                            "folder.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def process(self, cloud: PointCloud, labels: np.ndarray, completions: list,
                report: list, meshes: list | None) -> None:
        import json

        from cells.o3d import open3d as o3d
        from graphkit.atomic import atomic_write_text
        base = self.frame_path("")
        for c in completions:
            seen = cloud.points[(labels == c.label) & cloud.valid_mask()]
            pts = np.concatenate([seen, c.added]).astype(np.float64)
            colors = np.zeros((len(pts), 3))
            colors[:len(seen)] = 0.7
            colors[len(seen):] = (0.9, 0.1, 0.1)
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
            pc.colors = o3d.utility.Vector3dVector(colors)
            path = base.with_name(f"{base.name}_{c.label}.ply")
            path.parent.mkdir(parents=True, exist_ok=True)
            o3d.io.write_point_cloud(str(path), pc)
        report = [dict(r) for r in report]
        for m in meshes or []:
            path = base.with_name(f"{base.name}_{m.label}_mesh.ply")
            path.parent.mkdir(parents=True, exist_ok=True)
            o3d.io.write_triangle_mesh(str(path), m.mesh.to_open3d())
            for r in report:
                if r["label"] == m.label:
                    r["mesh"] = m.as_dict()
        atomic_write_text(base.with_name(base.name + ".json"), json.dumps(report, indent=1))
        self.advance()
