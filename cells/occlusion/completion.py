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

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from cells.geometry.plane import Plane
from cells.occlusion.codes import MISSING, OCCLUDED, Boundaries
from cells.occlusion.priors import (
    COMPLEXITY,
    PRIORS,
    Candidate,
    PriorName,
    box_of,
    box_surface,
    fitted_sphere,
    lying_cylinder,
    revolution,
    two_boxes,
    upright_cylinder,
)
from cells.sinks.base import FrameFileParams, FrameFileSink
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


def pinhole(points: np.ndarray) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of an organized cloud (H, W, 3) (``Intrinsics.from_cloud``)."""
    k = Intrinsics.from_cloud(points)
    return k.fx, k.fy, k.cx, k.cy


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
    centre, extents = box_of(coords, d.box_axes, floor)
    single = ("box", {"center": centre.tolist(), "axes": d.box_axes.tolist(),
                      "extents": extents.tolist()},
              box_surface(centre, d.box_axes, extents, spacing))
    primitives = [single] if "box" in priors else []
    if "cylinder" in priors and d.qualities.get("cylinder", 0.0) > 0:
        primitives.append(upright_cylinder(d, obj_points, plane_offset, spacing))
    if "sphere" in priors and d.qualities.get("sphere", 0.0) > 0:
        primitives.append(fitted_sphere(obj_points, spacing))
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
        makers = {"lying_cylinder": lambda: lying_cylinder(d, obj_points, floor, spacing),
                  "two_boxes": lambda: two_boxes(d, obj_points, floor, spacing,
                                                  float(np.prod(extents))),
                  "revolution": lambda: revolution(d, obj_points, floor, spacing)}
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

    candidate: Candidate
    explained: float
    contradiction: float
    seen: np.ndarray
    through: np.ndarray
    pixel: np.ndarray
    inside: np.ndarray

    @property
    def score(self) -> float:
        return self.explained - self.contradiction


def _judge(candidate: Candidate, pts: np.ndarray,
           cloud_points: np.ndarray, tolerance: float, spacing: float, camera: Intrinsics
           ) -> _Verdict:
    """The candidate's verdict: explained within ``tolerance`` (at least 1.5 sample
    spacings, or the sensor's noise), contradicted by what the sensor saw beyond it."""
    seen, through, pixel, inside = observe_samples(candidate[2], cloud_points, tolerance,
                                                   camera)
    contradiction = float(through.sum() / max(1, int(seen.sum() + through.sum())))
    explained = explained_share(candidate[2], pts, max(tolerance, 1.5 * spacing))
    return _Verdict(candidate, explained, contradiction, seen, through, pixel, inside)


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

    class Params(FrameFileParams):
        prefix: str = Field("repaired/frame_", description="File name prefix in the run "
                            "folder.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def process(self, cloud: PointCloud, labels: np.ndarray, completions: list,
                report: list, meshes: list | None) -> None:
        if self.skips():
            return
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
