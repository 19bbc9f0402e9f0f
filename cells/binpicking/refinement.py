"""The pose stages that judge and improve: screening the candidates on the depth image,
refining the screened by ICP and scoring them again, and the silhouette and colour cues
the learned acceptance weighs."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from pydantic import Field

from cells.binpicking.proposals import THREADS_DOC
from cells.binpicking.scene import Hypotheses, PoseScene
from cells.models.modelset import ModelSet
from cells.recognition.grid import PointGrid
from cells.recognition.refine import SELF_OCCLUSION_DOC, refined_hypotheses
from cells.recognition.verify import Hypothesis, distinct, score_hypothesis
from cells.recognition.warmup import CompilesAhead
from graphkit import Cell, Input, Output, Params

INLIER_DOC = "Verification distance, m."
CONFLICT_DOC = "Penalty per model point the sensor saw through."


class VerificationParams(Params):
    """What ScreenPoses and RefinePoses verify with, alike."""

    inlier: float = Field(0.005, gt=0, description=INLIER_DOC)
    conflict_weight: float = Field(1.0, ge=0, description=CONFLICT_DOC)
    self_occlusion: bool = Field(True, description=SELF_OCCLUSION_DOC)
    threads: int = Field(0, ge=0, description=THREADS_DOC)


class ScreenPoses(CompilesAhead, Cell):
    """Candidate poses screened: each after a few batched point-to-plane steps when they
    explain more of the depth image than before, scored on the image at twice the
    verification distance; the best of each group of near-duplicates first (clusters of
    neighbouring references land on the same object), then further tiers; the best
    ``refine_top`` over all models kept."""

    inputs = (Input("scene", PoseScene, "the indexed scene"),
              Input("models", ModelSet, "the models"),
              Input("proposed", Hypotheses, "candidate poses (PPFVoting)"),
              Input("flat", Hypotheses | None, "more candidates (FlatFacePoses), screened "
                    "with each model's proposed", default=None))
    outputs = (Output("hypotheses", Hypotheses, "the screened, coarse score and "
                      "explained pixels each, best first"),)

    kernels = ("cells.recognition.batch",)

    class Params(VerificationParams):
        inlier: float = Field(0.005, gt=0, description=INLIER_DOC + " The coarse score "
                              "uses twice this.")
        coarse_steps: int = Field(5, ge=0, description="Point-to-plane steps every "
                                  "candidate takes, batched (0: none).")
        step_reach: float = Field(0.012, gt=0, description="Correspondence distance of "
                                  "the first step, m; the steps shrink it geometrically "
                                  "to 0.6 × inlier.")
        overlap: float = Field(0.5, ge=0, le=1, description="A hypothesis sharing more "
                               "of its explained points with a better one is a "
                               "near-duplicate.")
        tiers: int = Field(1, ge=1, description="Tiers of the screened: tier k holds the "
                           "hypotheses with at most 'overlap' of their points covered k or "
                           "more times by better ones, after the tiers before "
                           "(verify.distinct; 1: the best of each group alone).")
        keep: int = Field(100, ge=1, description="Hypotheses kept (best coarse score "
                          "first, over all models) for refinement.")

    def process(self, scene: PoseScene, models: ModelSet, proposed: Hypotheses,
                flat: Hypotheses | None) -> dict[str, Any]:
        from cells.parallel import thread_count
        self._warmup.wait()
        p = self.params
        threads = thread_count(p.threads)
        coarse: list[Hypothesis] = []
        for model in models:
            given = proposed.of(model.name) + (flat.of(model.name) if flat else [])
            poses = np.array([h.pose for h in given]).reshape(-1, 4, 4)
            coarse += self._screen(model, poses, scene, threads)
        kept = distinct(coarse, p.overlap, p.tiers)[:p.keep]
        return {"hypotheses": Hypotheses(kept)}

    def _screen(self, model: Any, poses: np.ndarray, scene: PoseScene,
                threads: int) -> list[Hypothesis]:
        """Coarse hypotheses of one model's poses (H, 4, 4), scored on the image
        (explained pixels as their ``explained``), or by the KD-tree without one."""
        from cells.recognition.batch import batch_icp, image_scores
        p = self.params
        if scene.depth is None or scene.intrinsics is None:
            grid = PointGrid(scene.points, 2 * p.inlier)
            return [score_hypothesis(Hypothesis(model.name, pose), model.points[::4],
                                     model.normals[::4], grid, None, None, 2 * p.inlier,
                                     p.conflict_weight)
                    for pose in poses]
        pts, nrm = model.points[::4], model.normals[::4]
        score, pixels = image_scores(poses, pts, nrm, scene.depth, scene.intrinsics,
                                     2 * p.inlier, p.conflict_weight, scene.mask,
                                     p.self_occlusion)
        if p.coarse_steps:
            reach = tuple(np.geomspace(p.step_reach, 0.6 * p.inlier, p.coarse_steps))
            moved = batch_icp(poses, model.points[::8], model.normals[::8], scene.tree,
                              scene.points, scene.normals, reach, workers=threads,
                              association=scene.association)
            score2, pixels2 = image_scores(moved, pts, nrm, scene.depth, scene.intrinsics,
                                           2 * p.inlier, p.conflict_weight, scene.mask,
                                           p.self_occlusion)
            better = score2 > score
            poses = np.where(better[:, None, None], moved, poses)
            score = np.where(better, score2, score)
            pixels = [b if k else a for a, b, k in zip(pixels, pixels2, better)]
        return [Hypothesis(model.name, pose, float(s), explained=e)
                for pose, s, e in zip(poses, score, pixels)]


class RefinePoses(CompilesAhead, Cell):
    """Each hypothesis refined by ICP of the model's camera-facing points to the scene
    near it, the correspondence distance shrinking (d, d/2, 0.3 d) so a neighbouring
    part cannot pull it over, then verified against the depth image (explained,
    occluded and conflicting points, ``verify.py``) with the clutter cue: scene points
    continuing the posed surface past its outline (a part posed on another's face)."""

    inputs = (Input("scene", PoseScene, "the indexed scene"),
              Input("models", ModelSet, "the models"),
              Input("hypotheses", Hypotheses, "the hypotheses to refine"))
    outputs = (Output("hypotheses", Hypotheses, "refined, scored (score in about "
                      "[-1, 1], explained scene points, counts), in order"),)

    kernels = ("cells.recognition.grid_icp", "cells.recognition.verify")

    class Params(VerificationParams):
        clutter_weight: float = Field(2.0, ge=0, description="Penalty per scene point "
                                      "that continues the posed model's surface past its "
                                      "outline, as a share of its facing points: voting "
                                      "proposes many poses of flat parts lying on other "
                                      "parts' faces.")
        clutter_from: float = Field(0.3, description="Score from which the clutter cue "
                                    "is computed (it only lowers a score; below, the "
                                    "hypothesis is not accepted anyway).")
        icp_distance: float = Field(0.008, gt=0, description="ICP correspondence "
                                    "distance, m.")
        icp_iterations: int = Field(8, ge=0, description="ICP iterations per stage "
                                    "(0: none).")
        icp_stride: int = Field(2, ge=1, description="Every n-th camera-facing model "
                                "point takes part in ICP (the model is sampled finer than "
                                "the scene's voxels).")

    def process(self, scene: PoseScene, models: ModelSet,
                hypotheses: Hypotheses) -> dict[str, Any]:
        from cells.parallel import thread_count
        self._warmup.wait()
        p = self.params
        refined = refined_hypotheses(list(hypotheses), models, scene.points,
                                     scene.normals, scene.tree, scene.depth,
                                     scene.intrinsics, p, p.clutter_from,
                                     thread_count(p.threads))
        return {"hypotheses": Hypotheses(refined)}


class PoseCues(Cell):
    """The cues the learned acceptance weighs besides the verification counts: does
    the depth image jump at the posed part's outline (``silhouette.py``), and the colour
    of the points it explains (``colour.py``). Without a depth image, or below
    ``cues_from``, a hypothesis has no silhouette cues (unknown to the acceptance)."""

    inputs = (Input("scene", PoseScene, "the indexed scene"),
              Input("models", ModelSet, "the models"),
              Input("hypotheses", Hypotheses, "refined, scored hypotheses"))
    outputs = (Output("hypotheses", Hypotheses, "the same, with their cues and colour"),)

    class Params(Params):
        inlier: float = Field(0.005, gt=0, description=INLIER_DOC)
        cues_from: float = Field(0.2, description="Score from which the silhouette cues "
                                 "are computed (below, few hypotheses are right).")
        colour: bool = Field(True, description="Also the chromaticity of each "
                             "hypothesis' explained points, where the scene has colour.")

    def process(self, scene: PoseScene, models: ModelSet,
                hypotheses: Hypotheses) -> dict[str, Any]:
        from cells.recognition.colour import region_colour
        from cells.recognition.silhouette import silhouette_cues
        p = self.params
        image = scene.depth is not None and scene.intrinsics is not None
        colour = p.colour and scene.chroma is not None
        out = []
        # on one thread: the cues are many small numpy and ndimage steps, slower on
        # two that contend for the GIL
        for h in hypotheses:
            h = replace(h)
            if image and h.score >= p.cues_from:
                model = models.by_name(h.model)
                h.cues = silhouette_cues(model.points, model.normals, h.pose, scene.depth,
                                         scene.intrinsics, p.inlier)
            if colour:
                h.colour = region_colour(scene.chroma, h.explained)
            out.append(h)
        return {"hypotheses": Hypotheses(out)}
