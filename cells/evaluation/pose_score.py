"""Score a frame's 6D detections against the ground truth: pose recall and precision.

A true object counts when at least ``min_visible`` of it is visible. A detection is
correct when it names the object's model and its ADD-S error — the mean distance from
each model point under the detected pose to the nearest model point under the true pose
(Hinterstoisser et al., ACCV 2012; symmetric-aware) — is below ``max_error`` × the model's
diameter; each true object is matched at most once (greedy by error).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from cells.models.modelset import ModelSet
from cells.types import GroundTruth
from graphkit import Cell, Input, Output, Params


def add_s(points: np.ndarray, pose: np.ndarray, truth: np.ndarray) -> float:
    """ADD-S error (m) of ``pose`` against ``truth`` for model points (M, 3)."""
    a = points @ pose[:3, :3].T + pose[:3, 3]
    b = points @ truth[:3, :3].T + truth[:3, 3]
    return float(cKDTree(b).query(a)[0].mean())


def score_poses(detections: list, truth: GroundTruth, models: ModelSet,
                min_visible: float = 0.5, max_error: float = 0.1) -> dict[str, float]:
    known = {m.name for m in models}
    targets = [o for o in truth.objects if o.model in known]
    counted = [o for o in targets if o.visible_fraction >= min_visible]
    pairs = []
    for di, det in enumerate(detections):
        model = models.by_name(det.model)
        for ti, obj in enumerate(targets):
            if obj.model == det.model:
                err = add_s(model.points, det.pose, obj.pose)
                if err < max_error * model.diameter:
                    pairs.append((err, di, ti))
    used_d, used_t = set(), set()
    for err, di, ti in sorted(pairs):
        if di not in used_d and ti not in used_t:
            used_d.add(di)
            used_t.add(ti)
    found = sum(1 for ti in used_t if targets[ti].visible_fraction >= min_visible)
    return {"recall": found / len(counted) if counted else 1.0,
            "precision": len(used_d) / len(detections) if detections else 1.0,
            "objects": len(counted), "detections": len(detections),
            "correct": len(used_d), "found": found}


class PoseScore(Cell):
    """Pose recall (objects ≥ half visible found with ADD-S < 0.1 × diameter) and
    precision of one frame's detections; emits ``metrics`` for graphkit compare."""

    inputs = (Input("detections", list, "Detection per object (model, pose, score)"),
              Input("truth", GroundTruth | None, "the frame's truth; None, or labels "
                    "without object poses: not scored"),
              Input("models", ModelSet, "the models (points, diameters)"))
    outputs = (Output("metrics", dict, "{'recall', 'precision' in [0, 1], 'objects', "
                      "'detections', 'correct', 'found'}; absent for a frame with no "
                      "pose truth"),)

    class Params(Params):
        min_visible: float = Field(0.5, ge=0, le=1, description="Share of an object that "
                                   "must be visible for it to count.")
        max_error: float = Field(0.1, gt=0, description="ADD-S threshold as a share of "
                                 "the model diameter.")

    def process(self, detections: list, truth: GroundTruth | None,
                models: ModelSet) -> dict[str, Any]:
        if truth is None or not truth.objects:
            # a recording's labels (mOSD) say nothing of poses: no recall, no precision
            self.warn("no pose truth for this frame: not scored")
            return {}
        return {"metrics": score_poses(detections, truth, models, self.params.min_visible,
                                       self.params.max_error)}
