"""Describe each segmented object and recognize it against a small set of upright models.

As ORK's tabletop recognizer, models stand upright on the table, so a hypothesis has four
degrees of freedom (position on the plane and rotation about its normal); the fitted
primitive and the upright box give them. A model matches when its primitive kind is the
object's and its dimensions agree: score = fit quality × exp(−½ Σ((d − d_model) /
(σ·d_model))²).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cells.geometry.plane import Plane, cross3
from cells.tabletop.describe import ObjectDescription, describe
from cells.types import Detection, PointCloud
from graphkit import Cell, Input, Output, Params


class DescribeObjects(Cell):
    """Centroid, upright box, dimensions and best primitive of each labelled object."""

    inputs = (Input("cloud", PointCloud, "the cloud the labels belong to, metres"),
              Input("labels", np.ndarray, "0 none, 1 plane, 2.. objects"),
              Input("plane", Plane | None, "support plane: gives 'up' and the base",
                    default=None))
    outputs = (Output("objects", list, "one ObjectDescription per object label, in label "
                      "order"),)

    class Params(Params):
        tolerance: float = Field(0.006, gt=0, description="Surface distance counted as "
                                 "on a primitive, metres.")
        max_points: int = Field(500, ge=10, description="Points per object used for the "
                                "fits (a seeded random subset).")

    def process(self, cloud: PointCloud, labels: np.ndarray, plane: Plane | None
                ) -> dict[str, Any]:
        if labels.shape != cloud.shape:
            raise ValueError(f"labels have shape {labels.shape}, the cloud {cloud.shape}")
        flat = labels.reshape(-1)
        pts_all = cloud.points.reshape(-1, 3)
        up = plane.normal.astype(np.float64) if plane is not None else np.array([0, -1.0, 0])
        offset = None if plane is None else float(plane.offset)
        rng = np.random.default_rng(0)
        out = []
        objects = np.flatnonzero(flat >= 2)
        object_labels = flat[objects]
        for lab in range(2, int(flat.max(initial=0)) + 1):
            idx = objects[object_labels == lab]
            pts = pts_all[idx]
            pts = pts[np.isfinite(pts[:, 2])]
            count = len(pts)
            if count < 4:
                continue
            if count > self.params.max_points:
                pts = pts[rng.choice(count, self.params.max_points, replace=False)]
            desc = describe(pts.astype(np.float64), lab, up, offset, self.params.tolerance)
            desc.points = count
            out.append(desc)
        return {"objects": out}


class UprightModel(BaseModel):
    """A model of the recognition set: a primitive with its dimensions (metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str
    primitive: Literal["box", "cylinder", "sphere"]
    dims: list[float] = Field(description="box: [height, length, width]; cylinder: "
                              "[height, radius]; sphere: [radius]")


DEFAULT_MODELS = [
    UprightModel(name="mug", primitive="cylinder", dims=[0.10, 0.04]),
    UprightModel(name="can", primitive="cylinder", dims=[0.12, 0.033]),
    UprightModel(name="bottle", primitive="cylinder", dims=[0.22, 0.035]),
    UprightModel(name="bowl", primitive="cylinder", dims=[0.07, 0.08]),
    UprightModel(name="cereal_box", primitive="box", dims=[0.28, 0.19, 0.07]),
    UprightModel(name="small_box", primitive="box", dims=[0.08, 0.12, 0.08]),
    UprightModel(name="ball", primitive="sphere", dims=[0.045]),
]


def _observed_dims(obj: ObjectDescription, primitive: str) -> np.ndarray:
    if primitive == "box":
        e = obj.box_extents
        return np.array([e[0], max(e[1], e[2]), min(e[1], e[2])])
    fit = obj.fits.get(primitive, obj.primitive_params if obj.primitive == primitive else {})
    if primitive == "cylinder":
        return np.array([obj.box_extents[0], fit.get("radius", 0.0)])
    return np.array([fit.get("radius", 0.0)])


def upright_pose(obj: ObjectDescription) -> np.ndarray:
    """(4, 4) object-to-camera pose: z along the plane normal, x along the major axis,
    origin at the box centre."""
    pose = np.eye(4)
    up, major, _ = obj.box_axes
    pose[:3, 0], pose[:3, 2] = major, up
    pose[:3, 1] = cross3(up, major)
    pose[:3, 3] = obj.box_center
    return pose


class RecognizeUpright(Cell):
    """Best upright model for each described object (model id, 4×4 pose, score)."""

    inputs = (Input("objects", list, "ObjectDescription list from DescribeObjects"),)
    outputs = (Output("detections", list, "one Detection per object; model 'unknown' "
                      "below min_score"),)

    class Params(Params):
        models: list[UprightModel] = Field(default_factory=lambda: list(DEFAULT_MODELS),
                                           description="The recognition set.")
        sigma: float = Field(0.25, gt=0, description="Relative dimension tolerance.")
        min_score: float = Field(0.3, ge=0, le=1, description="Below this: 'unknown'.")

    def process(self, objects: list) -> dict[str, Any]:
        out = []
        for obj in objects:
            best, best_score = "unknown", 0.0
            for m in self.params.models:
                quality = obj.qualities.get(m.primitive, 0.0)
                d = _observed_dims(obj, m.primitive)
                ref = np.asarray(m.dims)
                rel = (d - ref) / (self.params.sigma * ref)
                score = float(quality * np.exp(-0.5 * float(rel @ rel)))
                if score > best_score:
                    best, best_score = m.name, score
            if best_score < self.params.min_score:
                best = "unknown"
            out.append(Detection(best, upright_pose(obj), best_score))
        return {"detections": out}
