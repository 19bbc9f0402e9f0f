"""Bin picking by local descriptors: ModelLibrary → keypoints → descriptors →
MatchDescriptors → GeometricConsistencyGrouping or Hough3DGrouping (swappable) →
EstimatePoses (RANSAC + ICP + verification) → detections."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from cells.models.modelset import Features, ModelSet
from cells.recognition import correspondence as cg
from cells.recognition.grid import PointGrid
from cells.recognition.refine import SELF_OCCLUSION_DOC, refined_hypotheses
from cells.recognition.verify import Hypothesis, score_hypothesis, select
from cells.types import Detection, RGBDFrame
from graphkit import Cell, Input, Output, Params

CORR_DOC = "model name -> Correspondences (model keypoint row, scene keypoint row)"


class MatchDescriptors(Cell):
    """Nearest model descriptor of each scene descriptor, per model (KD-tree), kept below
    a squared distance and passing the ratio test."""

    inputs = (Input("features", Features, "scene features with descriptors"),
              Input("model_features", dict, "model name -> features with descriptors"))
    outputs = (Output("correspondences", dict, CORR_DOC),)

    class Params(Params):
        max_dist2: float = Field(0.25, gt=0, description="Largest squared descriptor "
                                 "distance (PCL's tutorial uses 0.25 for SHOT).")
        ratio: float = Field(1.0, gt=0, le=1, description="Nearest / second nearest must "
                             "be below this (1: no ratio test).")
        k: int = Field(1, ge=1, le=20, description="Model descriptors matched per scene "
                       "descriptor (nearest first).")
        max_per_model: int = Field(1500, ge=10, description="Keep the closest this many "
                                   "correspondences per model.")

    def process(self, features: Features, model_features: dict) -> dict[str, Any]:
        out = {}
        for name, mf in model_features.items():
            c = cg.match(mf.descriptors, features.descriptors, self.params.max_dist2,
                         self.params.ratio, self.params.k)
            if len(c) > self.params.max_per_model:
                c = c.take(np.sort(np.argsort(c.dist2, kind="stable")
                                   [:self.params.max_per_model]))
            out[name] = c
        return {"correspondences": out}


class GroupingCell(Cell):
    """Base of grouping cells (same ports)."""

    abstract = True
    inputs = (Input("features", Features, "scene features"),
              Input("model_features", dict, "model features"),
              Input("correspondences", dict, CORR_DOC))
    outputs = (Output("groups", dict, "model name -> list of correspondence-row arrays, "
                      "one per object hypothesis"),)


class GeometricConsistencyGrouping(GroupingCell):
    """Geometric consistency (Chen & Bhanu 2007): pairwise distances agree."""

    class Params(Params):
        size: float = Field(0.008, gt=0, description="Allowed difference of pairwise "
                            "distances, m.")
        threshold: int = Field(5, ge=3, description="Minimum correspondences per group.")

    def process(self, features: Features, model_features: dict,
                correspondences: dict) -> dict[str, Any]:
        groups = {}
        for name, c in correspondences.items():
            mf = model_features[name]
            reach = float(np.linalg.norm(np.ptp(mf.points, axis=0))) if len(mf.points) else 0
            groups[name] = cg.group_geometric_consistency(
                c, mf.keypoint_xyz, features.keypoint_xyz, self.params.size,
                self.params.threshold, reach)
        return {"groups": groups}


class Hough3DGrouping(GroupingCell):
    """Hough voting for the model's centroid through local reference frames (Tombari &
    Di Stefano 2010)."""

    class Params(Params):
        bin_size: float = Field(0.01, gt=0, description="Hough bin size, m.")
        threshold: float = Field(5.0, gt=0, description="Minimum votes of a bin.")

    def process(self, features: Features, model_features: dict,
                correspondences: dict) -> dict[str, Any]:
        groups = {}
        for name, c in correspondences.items():
            mf = model_features[name]
            groups[name] = cg.group_hough(c, mf.keypoint_xyz, mf.frames,
                                          mf.points.mean(axis=0), features.keypoint_xyz,
                                          features.frames, self.params.bin_size,
                                          self.params.threshold)
        return {"groups": groups}


class VerifyParams(Params):
    """Verification and selection params shared by the pose cells."""

    inlier: float = Field(0.005, gt=0, description="Verification distance, m.")
    conflict_weight: float = Field(1.0, ge=0, description="Penalty per model point "
                                   "the sensor saw through.")
    min_score: float = Field(0.5, description="Smallest accepted score.")
    min_explained: int = Field(30, ge=1, description="Fewest scene points an accepted "
                               "hypothesis explains.")
    max_overlap: float = Field(0.3, ge=0, le=1, description="Largest share of its "
                               "explained points another accepted object may hold.")
    self_occlusion: bool = Field(False, description=SELF_OCCLUSION_DOC)
    clutter_weight: float = Field(0.0, ge=0, description="Penalty per scene point that "
                                  "continues the posed model's surface past its outline "
                                  "(a part posed on another's face), as a share of its "
                                  "facing points.")


def accepted(hyps: list[Hypothesis], p: VerifyParams) -> list[Detection]:
    """The consistent set of accepted hypotheses as detections, scores in [0, 1]."""
    chosen = select(hyps, p.min_score, p.min_explained, p.max_overlap)
    return [Detection(h.model, h.pose, float(np.clip(h.score, 0, 1))) for h in chosen]


def refined_detections(coarse: list[Hypothesis], models: ModelSet, scene: np.ndarray,
                       scene_normals: np.ndarray | None, tree: cKDTree,
                       depth: np.ndarray | None, intrinsics: Any, p: Any) -> list[Detection]:
    """The consistent set of accepted ``refine.refined_hypotheses`` (the clutter cue
    from ``p.min_score``)."""
    return accepted(refined_hypotheses(coarse, models, scene, scene_normals, tree, depth,
                                       intrinsics, p, p.min_score), p)


class EstimatePoses(Cell):
    """A pose per group (RANSAC on the correspondences, then ICP on the scene), verified
    against the depth image; the consistent set of accepted hypotheses as detections."""

    inputs = (Input("features", Features, "scene features"),
              Input("model_features", dict, "model features"),
              Input("correspondences", dict, CORR_DOC),
              Input("groups", dict, "model name -> groups of correspondence rows"),
              Input("models", ModelSet, "the models"),
              Input("frame", RGBDFrame | None, "depth and intrinsics for verification; "
                    "without it only the scene points are used", default=None))
    outputs = (Output("detections", list, "Detection per accepted object: model, pose "
                      "(4, 4) model -> camera in metres, score in [0, 1]"),)

    class Params(VerifyParams):
        ransac_inlier: float = Field(0.008, gt=0, description="RANSAC inlier distance, m.")
        ransac_iterations: int = Field(100, ge=1, description="RANSAC hypotheses per group.")
        icp_distance: float = Field(0.01, gt=0, description="ICP correspondence distance, m.")
        icp_iterations: int = Field(15, ge=0, description="ICP iterations per stage "
                                    "(0: no ICP).")
        icp_stride: int = Field(1, ge=1, description="Every n-th camera-facing model "
                                "point takes part in ICP.")
        max_groups: int = Field(30, ge=1, description="Groups kept per model, largest "
                                "first.")
        refine_top: int = Field(40, ge=1, description="Hypotheses (best coarse score "
                                "first) refined by ICP and scored again.")

    def process(self, features: Features, model_features: dict, correspondences: dict,
                groups: dict, models: ModelSet, frame: RGBDFrame | None) -> dict[str, Any]:
        p = self.params
        scene = features.points
        if len(scene) == 0:
            return {"detections": []}
        tree = cKDTree(scene)
        depth = frame.depth if frame is not None else None
        intr = frame.intrinsics if frame is not None else None
        coarse: list[Hypothesis] = []
        grid = PointGrid(scene, 2 * p.inlier)
        if depth is not None:
            depth = np.ascontiguousarray(depth, np.float64)  # (once, not per hypothesis)
        for name, gs in groups.items():
            model = models.by_name(name)
            mf, c = model_features[name], correspondences[name]
            for rows in sorted(gs, key=len, reverse=True)[:p.max_groups]:
                src = mf.keypoint_xyz[c.model_idx[rows]]
                dst = features.keypoint_xyz[c.scene_idx[rows]]
                pose, inl = cg.ransac_pose(src, dst, p.ransac_inlier, p.ransac_iterations)
                if inl.sum() < 3:
                    continue
                coarse.append(score_hypothesis(Hypothesis(name, pose), model.points,
                                               model.normals, grid, depth, intr,
                                               2 * p.inlier, p.conflict_weight,
                                               self_occlusion=p.self_occlusion))
        best = sorted(coarse, key=lambda h: -h.score)[:p.refine_top]
        return {"detections": refined_detections(best, models, scene, features.normals,
                                                 tree, depth, intr, p)}
