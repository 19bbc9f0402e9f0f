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
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, field_validator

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
    (``box``, ``cylinder`` or ``sphere``) and its parameters; sample spacing (m) for
    areas."""

    label: int
    added: np.ndarray
    primitive: str
    params: dict[str, Any]
    spacing: float

    @property
    def added_area(self) -> float:
        """Area of surface added, m² (samples × spacing²)."""
        return float(len(self.added) * self.spacing ** 2)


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


def cylinder_surface(center: np.ndarray, axis: np.ndarray, radius: float, height: float,
                     spacing: float) -> np.ndarray:
    """(N, 3) samples of a closed cylinder (side and both discs)."""
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    n_ang = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    ang = np.linspace(0, 2 * np.pi, n_ang, endpoint=False)
    hs = np.linspace(-height / 2, height / 2, max(2, int(np.ceil(height / spacing)) + 1))
    ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
    side = center + (radius * ring)[None, :, :] + hs[:, None, None] * axis
    discs = []
    for r in np.arange(spacing, radius, spacing):
        n = max(6, int(np.ceil(2 * np.pi * r / spacing)))
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        circle = r * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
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
                    camera: Intrinsics | None = None) -> Completion:
    """The completion of one object from its finite points (N, 3) and the organized cloud
    it was seen in; ``up``·p + ``plane_offset`` = 0 is the support plane. Points apart
    from the object's main body (mixed pixels between it and the background) are left
    out of the fit: the largest cluster of points closer than ``link`` is kept. With
    ``allowed`` (bool (H, W), ``hidden_region``), hidden samples are kept only where they
    project onto an allowed pixel or out of the image. ``camera``: the cloud's intrinsics
    (fitted once per frame by the caller; fitted here when not given)."""
    camera = camera or Intrinsics.from_cloud(cloud_points)
    from cells.segmentation.clusters import euclidean_clusters
    clusters = euclidean_clusters(obj_points, link, 1)
    if clusters:
        obj_points = obj_points[clusters[0]]
    d = describe(obj_points, label, up, plane_offset)
    # the box's faces at the 2nd/98th percentiles: min/max would sit on the noise
    coords = obj_points @ d.box_axes.T
    lo, hi = np.percentile(coords, [2, 98], axis=0)
    if plane_offset is not None:
        lo[0] = -plane_offset  # standing on the plane
    extents, centre = hi - lo, ((lo + hi) / 2) @ d.box_axes
    candidates = [("box", {"center": centre.tolist(), "axes": d.box_axes.tolist(),
                           "extents": extents.tolist()},
                   box_surface(centre, d.box_axes, extents, spacing))]
    cyl = d.qualities.get("cylinder", 0.0) > 0 and _cylinder(d, obj_points, plane_offset,
                                                             spacing)
    if cyl:
        candidates.append(cyl)
    sph = d.qualities.get("sphere", 0.0) > 0 and _sphere(obj_points, spacing)
    if sph:
        candidates.append(sph)
    # The best-fitting prior the depth image does not contradict: a box around a can
    # sticks out in front of it, where the sensor saw the can (or the table) beyond.
    candidates.sort(key=lambda c: -d.qualities.get(c[0], 0.0))
    best, best_ratio, best_keep = None, np.inf, None
    for cand in candidates:
        seen, through, pixel, inside = observe_samples(cand[2], cloud_points, tolerance,
                                                       camera)
        ratio = through.sum() / max(1, int(seen.sum() + through.sum()))
        keep = ~(seen | through)
        if allowed is not None:
            keep &= ~inside | allowed.reshape(-1)[pixel]
        if ratio <= max_contradiction:
            best, best_keep = cand, keep
            break
        if ratio < best_ratio:
            best, best_ratio, best_keep = cand, ratio, keep
    primitive, params, samples = best
    return Completion(label, samples[best_keep], primitive, params, spacing)


def _cylinder(d: Any, pts: np.ndarray, plane_offset: float | None, spacing: float
              ) -> tuple[str, dict[str, Any], np.ndarray] | None:
    """An upright cylinder on the plane: axis 'up', circle refined on the points."""
    from cells.geometry.fits import fit_circle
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


def _as_dict(c: Completion, boundary: dict[str, int] | None,
             completed: dict[str, int] | None = None) -> dict[str, Any]:
    out = {"label": c.label, "primitive": c.primitive,
           "params": {k: np.round(np.asarray(v, np.float64), 5).tolist()
                      for k, v in c.params.items()},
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
                                allowed=allowed, camera=camera)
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
