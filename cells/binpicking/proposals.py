"""The pose stages that propose: point-pair-feature voting, and flat faces laid on planar
patches. Each outputs every model's candidate poses, unscored, for ``ScreenPoses``."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.binpicking.scene import Hypotheses, PoseScene
from cells.models.modelset import ModelSet
from cells.recognition.verify import Hypothesis
from cells.recognition.warmup import CompilesAhead
from graphkit import Cell, Input, Output, Params

THREADS_DOC = ("Threads (0: OMP_NUM_THREADS when set, else all cores); results do not "
               "depend on it.")
MIN_SCENE_POINTS = 10  # fewer: no pose is proposed


def remembered(memo: dict[Any, Any], key: tuple, compute: Any) -> Any:
    """``compute()`` once per ``key`` in a cell's ``memo`` (objects that are not arrays,
    so not for ``ModelSet.cached``'s database)."""
    found = memo.get(key)
    if found is None:
        found = compute()
        memo[key] = found
    return found


class PPFVoting(CompilesAhead, Cell):
    """Pose candidates by point-pair-feature voting (Drost et al. 2010, ``ppf.py``): each
    model's table of point pairs, the scene's reference points voting with their
    neighbours, the votes clustered into poses and spread over the scene. Pairs of
    near-parallel normals are left out (``min_normal_angle``): on flat faces they match
    every face alike."""

    inputs = (Input("scene", PoseScene, "the indexed scene"),
              Input("models", ModelSet, "the models"))
    outputs = (Output("hypotheses", Hypotheses, "pose clusters of every model, most "
                      "votes first per model (score: 0, not yet scored)"),)

    class Params(Params):
        sampling: float = Field(0.06, gt=0, le=0.5, description="Point spacing for the "
                                "pairs, as a share of each model's diameter.")
        angle_step: float = Field(12.0, gt=0, le=90, description="Angle quantization, "
                                  "degrees.")
        min_normal_angle: float = Field(25.0, ge=0, lt=180, description="Pairs whose "
                                        "normals differ by less are not voted, degrees.")
        max_key_entries: int = Field(0, ge=0, description="Model pairs kept per "
                                     "feature key, weighted to keep their votes' sum "
                                     "(0: all; ppf.build_model).")
        ref_stride: int = Field(6, ge=1, description="Every n-th scene point is a "
                                "reference point.")
        colour_gate: float = Field(0.05, ge=0, description="Scene pairs whose "
                                   "chromaticities differ by more (L1) span two objects "
                                   "and are not voted (cells/recognition/colour.py; 0: "
                                   "every pair, as without colour).")
        hypotheses: int = Field(150, ge=1, description="Pose clusters kept per model.")
        spread: float = Field(0.3, ge=0, description="Pose clusters are spread over "
                              "the scene: those that no better one puts the model within "
                              "this share of its diameter of come first, so objects "
                              "that few pairs see get some (0: most votes first; "
                              "ppf.cluster_poses).")
        threads: int = Field(0, ge=0, description=THREADS_DOC)

    kernels = ("cells.recognition.ppf",)

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._memo: dict[Any, Any] = {}  # model tables and samples of this run

    def start(self) -> None:
        super().start()
        self._memo = {}

    def process(self, scene: PoseScene, models: ModelSet) -> dict[str, Any]:
        from cells.features.keypoints import uniform_keypoints
        from cells.parallel import thread_count
        from cells.recognition import ppf
        p = self.params
        if len(scene) < MIN_SCENE_POINTS:
            return {"hypotheses": Hypotheses()}
        threads = thread_count(p.threads)
        gate = p.colour_gate if p.colour_gate > 0 and scene.chroma is not None else np.inf
        angle, min_normal = np.radians(p.angle_step), np.radians(p.min_normal_angle)
        out: list[Hypothesis] = []
        for model in models:
            step = p.sampling * model.diameter

            def build(model: Any = model, step: float = step) -> dict[str, np.ndarray]:
                return {"index": uniform_keypoints(model.points, step)}

            sub = models.cached(model.name, {"ppf": "PPFVoting", "sampling": p.sampling},
                                build, self._memo)["index"]
            table = remembered(
                self._memo, (model.name, "ppf-table", step, angle, min_normal,
                             p.max_key_entries),
                lambda pts=model.points[sub], nrm=model.normals[sub], step=step:
                ppf.build_model(pts, nrm, step, angle, min_normal, p.max_key_entries))
            s_idx = uniform_keypoints(scene.points, step)
            refs = np.arange(0, len(s_idx), p.ref_stride)
            self._warmup.wait()  # (the tables above built while the kernels compiled)
            poses, votes = ppf.vote(table, scene.points[s_idx], scene.normals[s_idx], refs,
                                    model.diameter, threads=threads,
                                    chroma=None if scene.chroma is None else
                                    scene.chroma[s_idx], max_chroma_difference=gate)
            clusters = ppf.cluster_poses(poses, votes, 0.1 * model.diameter,
                                         np.radians(15), p.hypotheses, average=True,
                                         centre=model.points.mean(0),
                                         spread=p.spread * model.diameter)
            out += [Hypothesis(model.name, pose) for pose in clusters]
        return {"hypotheses": Hypotheses(out)}


class FlatFacePoses(Cell):
    """Pose candidates of parts lying flat: each model's planar faces laid on the scene's
    planar patches that show one whole (``planar.py``). A part lying flat shows one
    plane, whose pairs the voting leaves out."""

    inputs = (Input("scene", PoseScene, "the indexed scene"),
              Input("models", ModelSet, "the models"))
    outputs = (Output("hypotheses", Hypotheses, "face-on-patch poses of every model "
                      "(score: 0, not yet scored)"),)

    class Params(Params):
        radius: float = Field(0.0045, gt=0, description="Neighbour distance of the "
                              "planar patches' region growing, m (1.5 × the scene's "
                              "voxel).")

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._memo: dict[Any, Any] = {}  # the models' planar faces, once a run

    def start(self) -> None:
        self._memo = {}

    def process(self, scene: PoseScene, models: ModelSet) -> dict[str, Any]:
        from cells.recognition.planar import flat_hypotheses, planar_patches
        r = self.params.radius
        if len(scene) < MIN_SCENE_POINTS:
            return {"hypotheses": Hypotheses()}
        patches = planar_patches(scene.points, scene.normals, r)
        out: list[Hypothesis] = []
        if not patches:
            return {"hypotheses": Hypotheses()}
        for model in models:
            faces = remembered(self._memo, (model.name, "planar-faces", r),
                               lambda model=model: planar_patches(
                                   model.points, model.normals, r, min_points=30))
            out += [Hypothesis(model.name, pose) for pose in flat_hypotheses(faces, patches)]
        return {"hypotheses": Hypotheses(out)}
