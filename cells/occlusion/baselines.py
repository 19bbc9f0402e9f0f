"""The occlusion study's baselines as repair cells with CompleteObjects' ports, so the
comparison it could not finish is one ``--set complete.cell=…`` away:

* ``ConvexHullCompletion`` — convex-hull shrink-wrapping: the hull of the object's points
  is sampled every ``spacing``; samples within ``snap`` of a measured point are wrapped
  onto it (the data covers them), the rest is the added surface. It knows nothing of the
  support plane, the views or the boundary classes.
* ``NoCompletion`` — nothing added: with ``--set mesh.fair_steps=0`` the graph is plain
  hole filling of the measured surface.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field
from scipy.spatial import ConvexHull, QhullError, cKDTree

from cells.geometry.plane import Plane
from cells.occlusion.codes import Boundaries
from cells.occlusion.completion import (
    Completion,
    _as_dict,
    object_points,
    summaries_by_label,
)
from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params


def hull_samples(points: np.ndarray, spacing: float,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """(M, 3) points uniformly on the convex hull of ``points`` (N, 3), about one per
    ``spacing``² of its area; empty when the points span no volume."""
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return np.empty((0, 3))
    tri = points[hull.simplices]  # (T, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                axis=1)
    n = max(1, round(float(area.sum()) / spacing ** 2))
    rng = rng or np.random.default_rng(0)
    which = rng.choice(len(tri), n, p=area / area.sum())
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    t = tri[which]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def convex_hull_completion(obj_points: np.ndarray, label: int, spacing: float = 0.005,
                           snap: float = 0.01, link: float = 0.01) -> Completion:
    """The shrink-wrapped convex hull of one object's points (N, 3), metres: the hull
    samples farther than ``snap`` from every point are what it adds. As for the shape
    prior, stray points (mixed pixels between the object and what lies behind) are left
    out first: the largest cluster of points closer than ``link`` is kept."""
    from cells.segmentation.clusters import euclidean_clusters
    clusters = euclidean_clusters(obj_points, link, 1)
    if clusters:
        obj_points = obj_points[clusters[0]]
    samples = hull_samples(obj_points, spacing)
    if len(samples):
        d, _ = cKDTree(obj_points).query(samples, distance_upper_bound=snap)
        samples = samples[~np.isfinite(d)]
    return Completion(label, samples, "convex_hull", {"snap": snap}, spacing)


class RepairBaseline(Cell):
    """A baseline repair cell: CompleteObjects' ports, one ``complete`` per object."""

    abstract = True
    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"),
              Input("plane", Plane | None, "the support plane (unused by the baseline)"),
              Input("boundaries", list, "ClassifyBoundaries.summary, for the report",
                    default=None),
              Input("classes", Boundaries | None, "unused by the baseline", default=None))
    outputs = (Output("completions", list, "Completion per object (added points)"),
               Output("report", list, "per object: prior, added area, boundary pixels"))

    class Params(Params):
        spacing: float = Field(0.005, gt=0, description="Sample spacing, metres.")
        min_points: int = Field(50, ge=4, description="Objects with fewer points are "
                                "left alone.")

    def complete(self, pts: np.ndarray, label: int) -> Completion:
        raise NotImplementedError

    def process(self, cloud: PointCloud, labels: np.ndarray, plane: Plane | None,
                boundaries: list | None, classes: Boundaries | None = None
                ) -> dict[str, Any]:
        if not cloud.organized or labels.shape != cloud.shape:
            self.warn("needs an organized cloud and its labels: nothing completed")
            return {"completions": [], "report": []}
        by_label = summaries_by_label(boundaries)
        out, report = [], []
        for label, pts in object_points(cloud, labels, self.params.min_points):
            c = self.complete(pts, label)
            out.append(c)
            report.append(_as_dict(c, by_label.get(label)))
        return {"completions": out, "report": report}


class ConvexHullCompletion(RepairBaseline):
    """Baseline repair: each object's convex hull, shrink-wrapped onto its points (see the
    module doc)."""

    class Params(RepairBaseline.Params):
        snap: float = Field(0.01, gt=0, description="Hull samples this close to a point "
                            "are covered by the data, metres.")

    def complete(self, pts: np.ndarray, label: int) -> Completion:
        return convex_hull_completion(pts, label, self.params.spacing, self.params.snap)


class NoCompletion(RepairBaseline):
    """Baseline repair: nothing added (with mesh.fair_steps=0: plain hole filling)."""

    def complete(self, pts: np.ndarray, label: int) -> Completion:
        return Completion(label, np.empty((0, 3)), "none", {}, self.params.spacing)
