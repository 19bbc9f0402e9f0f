"""Bin-picking cells: the model library, matching, grouping (swappable), poses.

ModelLibrary → keypoints → descriptors → MatchDescriptors → GeometricConsistencyGrouping
or Hough3DGrouping → EstimatePoses (RANSAC + ICP + verification) → detections.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from cells.models.modelset import Features, ModelSet
from cells.recognition import correspondence as cg
from cells.recognition.verify import Hypothesis, distinct, score_hypothesis, select
from cells.types import Detection, PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params, Seekable

CORR_DOC = "model name -> Correspondences (model keypoint row, scene keypoint row)"


class ModelLibrary(Cell, Seekable):
    """The models to recognize, from a model database file or the simulator's parts;
    the same model set every frame (its feature cache lives for the run)."""

    outputs = (Output("models", ModelSet, "the models and the database that keeps their "
                      "features"),)

    class Params(Params):
        db: str = Field("sim:bin_parts", description="Path of a model database "
                        "(graphkit models add …), or 'sim:bin_parts' for the simulator's "
                        "parts sampled at 'resolution'.")
        names: list[str] | None = Field(None, description="Only these models (default "
                                        "all in the database).")
        resolution: float = Field(0.003, gt=0, description="Sampling of the simulator's "
                                  "parts, m.")

    def start(self) -> None:
        from cells.models.sets import model_set_names, named_model_set
        if self.params.db in model_set_names():
            models, db = named_model_set(self.params.db, self.params.resolution), None
        else:
            from cells.models.db import ModelDB
            db = ModelDB(self.params.db, create=False)
            models = [db.get(n) for n in (self.params.names or db.names())]
            if not models:
                raise ValueError(f"{self.params.db}: the database holds no models")
        if self.params.names and db is None:
            known = {m.name for m in models}
            missing = set(self.params.names) - known
            if missing:
                raise ValueError(f"no simulated part {sorted(missing)}; parts: "
                                 f"{sorted(known)}")
            models = [m for m in models if m.name in self.params.names]
        self._set = ModelSet(models, db)

    def process(self) -> dict[str, Any]:
        return {"models": self._set}

    def frame_count(self) -> None:
        return None

    def seek(self, index: int) -> None:
        pass

    def stop(self) -> None:
        if getattr(self, "_set", None) is not None and self._set.db is not None:
            self._set.db.close()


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


def refine(model: Any, pose: np.ndarray, scene: np.ndarray, scene_normals: np.ndarray,
           tree: cKDTree, distance: float, iterations: int, stride: int = 1) -> np.ndarray:
    """Point-to-point ICP of the model's camera-facing points (every ``stride``-th) to
    the scene near the hypothesis, with the correspondence distance shrinking (d, d/2,
    0.3 d) so a neighbouring part cannot pull the pose over (``grid_icp.icp_stages``).
    Facing points only: the far side of a thin part, never seen, would otherwise be
    pulled onto the near side. (Point-to-plane slid along the flat faces of parts onto
    their neighbours in tests.)"""
    from cells.recognition.grid_icp import icp_stages
    near = tree.query_ball_point(pose[:3, :3] @ model.points.mean(axis=0) + pose[:3, 3],
                                 model.diameter * 0.75)
    if len(near) < 10:
        return pose
    return icp_stages(model.points, model.normals, scene[near], pose,
                      (distance, distance / 2, distance * 0.3), iterations, stride)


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


SELF_OCCLUSION_DOC = ("Leave out of the score the model points the posed model hides "
                      "itself (a z-buffer of its own points): a concave part cannot show "
                      "them.")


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


def refined_hypotheses(coarse: list[Hypothesis], models: ModelSet, scene: np.ndarray,
                       scene_normals: np.ndarray | None, tree: cKDTree,
                       depth: np.ndarray | None, intrinsics: Any, p: Any,
                       clutter_from: float | None = None, threads: int = 1
                       ) -> list[Hypothesis]:
    """Each coarse hypothesis refined by ICP (``p.icp_iterations``, ``p.icp_distance``)
    and scored again at the verification distance (the clutter cue from
    ``clutter_from``, default ``p.min_score``), on ``threads`` threads (the numba ICP
    releases the GIL)."""
    from cells.parallel import thread_map

    def one(h: Hypothesis) -> Hypothesis:
        model = models.by_name(h.model)
        pose = h.pose
        if p.icp_iterations:
            pose = refine(model, pose, scene, scene_normals, tree, p.icp_distance,
                          p.icp_iterations, p.icp_stride)
        return score_hypothesis(
            Hypothesis(h.model, pose), model.points, model.normals, scene, tree, depth,
            intrinsics, p.inlier, p.conflict_weight, scene_normals, p.clutter_weight,
            clutter_from=p.min_score if clutter_from is None else clutter_from,
            self_occlusion=p.self_occlusion)
    return thread_map(one, coarse, threads)


def refined_detections(coarse: list[Hypothesis], models: ModelSet, scene: np.ndarray,
                       scene_normals: np.ndarray | None, tree: cKDTree,
                       depth: np.ndarray | None, intrinsics: Any, p: Any) -> list[Detection]:
    """The consistent set of accepted ``refined_hypotheses``."""
    return accepted(refined_hypotheses(coarse, models, scene, scene_normals, tree, depth,
                                       intrinsics, p), p)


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
                                               model.normals, scene, tree, depth, intr,
                                               2 * p.inlier, p.conflict_weight,
                                               self_occlusion=p.self_occlusion))
        best = sorted(coarse, key=lambda h: -h.score)[:p.refine_top]
        return {"detections": refined_detections(best, models, scene, features.normals,
                                                 tree, depth, intr, p)}


class PPFPoses(Cell):
    """Poses by point-pair-feature voting (Drost et al. 2010), screened, refined by ICP and
    verified like EstimatePoses: the keypoint-free alternative for parts with flat faces,
    where local descriptors are ambiguous. Pairs of near-parallel normals are left out of
    the voting (``min_normal_angle``): on flat faces they match every face alike."""

    inputs = (Input("cloud", PointCloud, "scene with normals, m"),
              Input("models", ModelSet, "the models"),
              Input("frame", RGBDFrame | None, "depth and intrinsics for verification",
                    default=None))
    outputs = (Output("detections", list, "Detection per accepted object: model, pose "
                      "(4, 4) model -> camera in metres, score in [0, 1]"),)

    class Params(VerifyParams):
        min_score: float = Field(0.62, description="Smallest accepted score.")
        self_occlusion: bool = Field(True, description=SELF_OCCLUSION_DOC)
        clutter_weight: float = Field(2.0, ge=0, description="Penalty per scene point "
                                      "that continues the posed model's surface past its "
                                      "outline, as a share of its facing points: voting "
                                      "proposes many poses of flat parts lying on other "
                                      "parts' faces.")
        sampling: float = Field(0.06, gt=0, le=0.5, description="Point spacing for the "
                                "pairs, as a share of each model's diameter.")
        angle_step: float = Field(12.0, gt=0, le=90, description="Angle quantization, "
                                  "degrees.")
        min_normal_angle: float = Field(25.0, ge=0, lt=180, description="Pairs whose "
                                        "normals differ by less are not voted, degrees.")
        max_key_entries: int = Field(0, ge=0, description="Model pairs kept per "
                                     "feature key, weighted to keep their votes' sum "
                                     "(0: all; ppf.build_model).")
        ref_stride: int = Field(4, ge=1, description="Every n-th scene point is a "
                                "reference point.")
        colour_gate: float = Field(0.05, ge=0, description="Scene pairs whose "
                                   "chromaticities differ by more (L1) span two objects "
                                   "and are not voted (cells/recognition/colour.py; 0: "
                                   "every pair, as without colour).")
        hypotheses: int = Field(250, ge=1, description="Pose clusters per model, "
                                "screened by a coarse score on the depth image.")
        spread: float = Field(0.3, ge=0, description="Pose clusters are spread over "
                              "the scene: those that no better one puts the model within "
                              "this share of its diameter of come first, so objects "
                              "that few pairs see get some (0: most votes first; "
                              "ppf.cluster_poses).")
        refine_top: int = Field(150, ge=1, description="Hypotheses (best coarse score "
                                "first, over all models) refined by ICP and scored again.")
        screen_overlap: float = Field(0.5, ge=0, le=1, description="A coarse hypothesis "
                                      "sharing more of its explained points with a better "
                                      "one is a near-duplicate and not refined.")
        screen_tiers: int = Field(1, ge=1, description="Tiers of the screened: tier k "
                                  "holds the coarse hypotheses with at most "
                                  "screen_overlap of their points covered k or more "
                                  "times by better ones, refined after the tiers before "
                                  "(verify.distinct; 1: the best of each group alone).")
        flat_faces: bool = Field(True, description="Also pose each model by laying one "
                                 "of its planar faces on a scene patch that shows it "
                                 "whole: a part lying flat shows one plane, which the "
                                 "voting leaves out (cells/recognition/planar.py).")
        flat_radius: float = Field(0.0045, gt=0, description="Neighbour distance of the "
                                   "planar patches' region growing, m (1.5 × the "
                                   "scene's voxel).")
        icp_distance: float = Field(0.008, gt=0, description="ICP correspondence distance, m.")
        icp_iterations: int = Field(8, ge=0, description="ICP iterations (0: none).")
        icp_stride: int = Field(2, ge=1, description="Every n-th camera-facing model "
                                "point takes part in the final ICP (the model is sampled "
                                "finer than the scene's voxels).")
        coarse_steps: int = Field(5, ge=0, description="Point-to-plane steps every pose "
                                  "cluster takes before screening, batched (0: none).")
        acceptance: Literal["learned", "score"] = Field(
            "learned", description="'learned': trees trained on simulated bins of the "
            "model database's parts (graphkit models train; the simulator's parts: "
            "shipped, cells/trained/) weigh each refined hypothesis' verification counts "
            "and silhouette cues, then its colour against the scene's confident "
            "hypotheses (cells/recognition/acceptance.py, silhouette.py, colour.py); "
            "'score': the score above min_score.")
        min_probability: float = Field(0.4, ge=0, le=1, description="Smallest accepted "
                                       "probability of a right pose ('learned').")
        choose_by: Literal["expected_points", "probability"] = Field(
            "expected_points", description="Order of the greedy choice among the "
            "accepted ('learned'): 'expected_points', probability × explained scene "
            "points, so of two rival poses on one part about as probable, the one "
            "explaining more of what is seen comes first (a rival is often the part "
            "turned over); 'probability' alone.")
        colour_consistency: bool = Field(True, description="The learned acceptance also "
                                         "weighs how each hypothesis' colour agrees with "
                                         "the scene's confident ones (parts of one model "
                                         "look alike); off where they do not.")
        consider_from: float = Field(0.3, description="Score from which the clutter cue "
                                     "is computed for the learned acceptance.")
        cues_from: float = Field(0.2, description="Score from which the silhouette cues "
                                 "are computed for the learned acceptance (below, they are "
                                 "unknown to it: a third of the refined hypotheses, few "
                                 "of them right).")
        association: Literal["projective", "nearest"] = Field(
            "projective", description="Partners of the batched point-to-plane steps: "
            "the scene point at each model point's pixel ('projective', with the depth "
            "image), or the nearest one (a KD-tree query).")
        threads: int = Field(0, ge=0, description="Threads for voting, the batched "
                             "steps' KD-tree queries and the final ICP (0: "
                             "OMP_NUM_THREADS when set, else all cores); results do not "
                             "depend on it.")

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._memo: dict[Any, Any] = {}  # model tables, faces and samples of this run

    def start(self) -> None:
        self._memo = {}
        self._acceptances: dict[str, Any] = {}  # database path → its acceptance

    def process(self, cloud: PointCloud, models: ModelSet,
                frame: RGBDFrame | None) -> dict[str, Any]:
        p = self.params
        hyps = self.hypotheses(cloud, models, frame)
        if p.acceptance == "score":
            return {"detections": accepted(hyps, p)}
        from cells.recognition.acceptance import probabilities
        for h, prob in zip(hyps, probabilities(self._acceptance(models), hyps,
                                               p.colour_consistency)):
            h.score = float(prob)
        chosen = select(hyps, p.min_probability, p.min_explained, p.max_overlap,
                        rank=_expected_points if p.choose_by == "expected_points" else None)
        return {"detections": [Detection(h.model, h.pose, h.score) for h in chosen]}

    def _acceptance(self, models: ModelSet) -> Any:
        """The learned acceptance of ``models``' database (read once a run; a database
        without its own warns once and gets the shipped one)."""
        key = str(models.db.path) if models.db is not None else ""
        if key not in self._acceptances:
            from cells.recognition.acceptance import for_database
            self._acceptances[key], warning = for_database(models.db)
            if warning:
                self.warn(warning)
        return self._acceptances[key]

    def hypotheses(self, cloud: PointCloud, models: ModelSet,
                   frame: RGBDFrame | None) -> list[Hypothesis]:
        """The refined, scored hypotheses the acceptance weighs (camera frame)."""
        from cells.features.local_cells import scene_arrays
        from cells.parallel import thread_count
        from cells.recognition.batch import ProjectiveAssociation, scene_mask
        from cells.recognition.colour import region_colour, scene_chromaticity
        p = self.params
        threads = thread_count(p.threads)
        scene, scene_n = scene_arrays(cloud)
        if len(scene) < 10:
            return []
        chroma = scene_chromaticity(cloud)
        gate = p.colour_gate if p.colour_gate > 0 and chroma is not None else np.inf
        tree = cKDTree(scene)
        depth = frame.depth if frame is not None else None
        intr = frame.intrinsics if frame is not None else None
        mask = association = None
        if depth is not None and intr is not None:
            mask = scene_mask(scene, intr, depth.shape)
            if p.association == "projective":
                association = ProjectiveAssociation(scene, intr, depth.shape)
        coarse = self._candidates(models, scene, scene_n, chroma, gate, tree, depth, intr,
                                  mask, threads, association)
        # the best of each group of near-duplicates (clusters of neighbouring references
        # land on the same object) first, so the refined ones are as many objects as can
        # be; then the further tiers
        screened = distinct(coarse, p.screen_overlap, p.screen_tiers)
        clutter_from = p.min_score if p.acceptance == "score" else p.consider_from
        refined = refined_hypotheses(screened[:p.refine_top], models, scene, scene_n, tree,
                                     depth, intr, p, clutter_from, threads)
        if p.acceptance == "learned" and depth is not None and intr is not None:
            from cells.recognition.silhouette import silhouette_cues

            def cues(h: Hypothesis) -> np.ndarray:
                model = models.by_name(h.model)
                return silhouette_cues(model.points, model.normals, h.pose, depth, intr,
                                       p.inlier)
            # on one thread: the cues are many small numpy and ndimage steps, slower
            # on two that contend for the GIL (100 against 145 ms per frame)
            for h in refined:
                if h.score >= p.cues_from:
                    h.cues = cues(h)
        if chroma is not None and p.acceptance == "learned" and p.colour_consistency:
            for h in refined:  # for the acceptance's second stage alone
                h.colour = region_colour(chroma, h.explained)
        return refined

    def _candidates(self, models: ModelSet, scene: np.ndarray, scene_n: np.ndarray,
                    chroma: np.ndarray | None, gate: float, tree: cKDTree,
                    depth: np.ndarray | None, intr: Any, mask: np.ndarray | None,
                    threads: int, association: Any) -> list[Hypothesis]:
        """Every model's pose clusters (``p.hypotheses``), screened."""
        from cells.recognition import planar, ppf
        p = self.params
        angle = np.radians(p.angle_step)
        patches = planar.planar_patches(scene, scene_n, p.flat_radius) if p.flat_faces \
            else []
        coarse: list[Hypothesis] = []
        for model in models:
            step = p.sampling * model.diameter
            recipe = {"ppf": "PPFPoses", "sampling": p.sampling}

            def build(model: Any = model, step: float = step) -> dict[str, np.ndarray]:
                from cells.features.keypoints import uniform_keypoints
                return {"index": uniform_keypoints(model.points, step)}

            sub = models.cached(model.name, recipe, build, self._memo)["index"]
            table = self._table(model.name, model.points[sub], model.normals[sub],
                                step, angle, np.radians(p.min_normal_angle),
                                p.max_key_entries)
            s_idx = _thin(scene, step)
            refs = np.arange(0, len(s_idx), p.ref_stride)
            poses, votes = ppf.vote(table, scene[s_idx], scene_n[s_idx], refs,
                                    model.diameter, threads=threads,
                                    chroma=None if chroma is None else chroma[s_idx],
                                    max_chroma_difference=gate)
            found = np.array(ppf.cluster_poses(
                poses, votes, 0.1 * model.diameter, np.radians(15), p.hypotheses,
                average=True, centre=model.points.mean(0), spread=p.spread * model.diameter)
            ).reshape(-1, 4, 4)
            if patches:
                faces = self._faces(model, p.flat_radius)
                found = np.concatenate([found, planar.flat_hypotheses(faces, patches)])
            coarse += self._screen(model, found, scene, scene_n, tree, depth, intr,
                                   mask, threads, association)
        return coarse

    def _screen(self, model: Any, poses: np.ndarray, scene: np.ndarray,
                scene_n: np.ndarray, tree: cKDTree, depth: np.ndarray | None,
                intr: Any, mask: np.ndarray | None, threads: int = 1,
                association: Any = None) -> list[Hypothesis]:
        """Coarse hypotheses of one model's pose clusters (H, 4, 4): each after a few
        batched point-to-plane steps when they explain more of the depth image than
        before, scored on the image (explained pixels as their ``explained``)."""
        from cells.recognition.batch import batch_icp, image_scores
        p = self.params
        if depth is None or intr is None:  # no image: the KD-tree score of verify
            return [score_hypothesis(Hypothesis(model.name, pose), model.points[::4],
                                     model.normals[::4], scene, tree, None, None,
                                     2 * p.inlier, p.conflict_weight) for pose in poses]
        pts, nrm = model.points[::4], model.normals[::4]
        score, pixels = image_scores(poses, pts, nrm, depth, intr, 2 * p.inlier,
                                     p.conflict_weight, mask, p.self_occlusion)
        if p.coarse_steps:
            reach = tuple(np.geomspace(1.5 * p.icp_distance, 0.6 * p.inlier,
                                       p.coarse_steps))
            moved = batch_icp(poses, model.points[::8], model.normals[::8], tree, scene,
                              scene_n, reach, workers=threads, association=association)
            score2, pixels2 = image_scores(moved, pts, nrm, depth, intr, 2 * p.inlier,
                                           p.conflict_weight, mask, p.self_occlusion)
            better = score2 > score
            poses = np.where(better[:, None, None], moved, poses)
            score = np.where(better, score2, score)
            pixels = [b if k else a for a, b, k in zip(pixels, pixels2, better)]
        return [Hypothesis(model.name, pose, float(s), explained=e)
                for pose, s, e in zip(poses, score, pixels)]

    def _faces(self, model: Any, radius: float) -> list[Any]:
        """The model's planar faces (``planar.planar_patches``), computed once a run."""
        from cells.recognition.planar import planar_patches
        return _remembered(self._memo, (model.name, "planar-faces", radius),
                           lambda: planar_patches(model.points, model.normals, radius,
                                                  min_points=30))

    def _table(self, name: str, pts: np.ndarray, nrm: np.ndarray, step: float,
               angle: float, min_normal: float, max_entries: int = 0) -> Any:
        from cells.recognition import ppf
        return _remembered(self._memo, (name, "ppf-table", step, angle, min_normal, max_entries),
                           lambda: ppf.build_model(pts, nrm, step, angle, min_normal,
                                                   max_entries))


def _remembered(memo: dict[Any, Any], key: tuple, compute: Any) -> Any:
    """``compute()`` once per ``key`` in a cell's ``memo`` (objects that are not arrays,
    so not for ``ModelSet.cached``'s database)."""
    found = memo.get(key)
    if found is None:
        found = compute()
        memo[key] = found
    return found


def _expected_points(h: Hypothesis) -> float:
    """A hypothesis' expected count of rightly explained scene points: its probability
    (``score``) × the points it explains."""
    return h.score * (len(h.explained) if h.explained is not None else 0)


def _thin(points: np.ndarray, step: float) -> np.ndarray:
    from cells.features.keypoints import uniform_keypoints
    return uniform_keypoints(points, step)
