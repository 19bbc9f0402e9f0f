"""A learned acceptance of refined pose hypotheses: gradient-boosted trees on each
hypothesis' verification counts, trained on simulated bins against their true poses.

The verification score ``(explained − conflicts) / facing`` alone ranks a right pose of a
half-hidden flat part below a wrong pose lying on another part's face about as often as
not (ROC AUC 0.85 on 30 bins). The trees see the counts behind it separately — explained
scene points, camera-facing model points, conflicts, the clutter cue, their shares, the
distance, and the pixel-level silhouette cues of ``silhouette.py`` (does the depth image
jump at the posed part's outline?) — and give the probability that the pose is within
ADD-S 0.1 of the diameter of a true one. They are model-agnostic (no part names), so
they serve any model database. Trained once on bins of seeds from 7000 (disjoint from the
ones ``tools/eval_poses.py`` scores), cached like the boundary classifier
(``cells/model_cache.py``). scikit-learn's ``HistGradientBoostingClassifier``.

A second stage weighs each hypothesis against the rest of its scene: its first-stage
probability and how its colour agrees with the confident hypotheses of its own model and
of the others (``colour.consistency_features``: parts of one kind look alike in a bin).
Its training sees first-stage probabilities of bins the first stage was not fitted on
(``folds``-fold by scene), as it will on new bins. Scenes without colour get the first
stage alone.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cells import model_cache as cached
from cells.recognition.colour import consistency_features
from cells.recognition.silhouette import CUES
from cells.recognition.verify import Hypothesis

TRAIN_SEED = 7000
FEATURES = ("score", "explained", "facing", "conflicts", "clutter", "conflict share",
            "clutter share", "explained share", "distance (m)", *CUES)
GRAPH = Path(__file__).resolve().parents[2] / "graphs" / "bin_picking_ppf.yaml"


@dataclass(frozen=True)
class AcceptanceSettings:
    """What the acceptance is trained on and how (part of the cache key)."""

    scenes: int = 180
    seed: int = TRAIN_SEED
    iterations: int = 200
    leaves: int = 15
    learning_rate: float = 0.05
    folds: int = 5
    reference: float = 0.5  # first-stage probability of a colour reference


@dataclass
class Acceptance:
    """The trained stages: ``first`` on ``FEATURES``, ``second`` on ``FEATURES`` and
    ``colour.CONSISTENCY``."""

    first: Any
    second: Any
    reference: float


@dataclass
class SceneSamples:
    """One training bin: the features of its refined hypotheses and what they need for
    the second stage."""

    x: np.ndarray  # (N, len(FEATURES))
    y: np.ndarray  # (N,) right pose or not
    models: list[str]
    colours: np.ndarray  # (N, 3) chromaticity
    explained: list[np.ndarray | None]


def hypothesis_features(hyps: list[Hypothesis]) -> np.ndarray:
    """(N, len(FEATURES)) float features of scored hypotheses (see ``FEATURES``); the
    silhouette cues are NaN (unknown to the trees) where a hypothesis has none."""
    rows = []
    unknown = [np.nan] * len(CUES)
    for h in hyps:
        explained = len(h.explained) if h.explained is not None else 0
        facing = max(h.visible, 1)
        rows.append([h.score, explained, h.visible, h.conflicts, h.clutter,
                     h.conflicts / facing, h.clutter / facing, explained / facing,
                     float(h.pose[2, 3]),
                     *(h.cues.tolist() if h.cues is not None else unknown)])
    return np.array(rows, float).reshape(len(rows), len(FEATURES))


def hypothesis_colours(hyps: list[Hypothesis]) -> np.ndarray:
    """(N, 3) chromaticity of each hypothesis' explained points (NaN: none known)."""
    unknown = np.full(3, np.nan)
    return np.array([h.colour if h.colour is not None else unknown for h in hyps],
                    float).reshape(len(hyps), 3)


def second_stage_features(x: np.ndarray, first: np.ndarray, models: list[str],
                          colours: np.ndarray, explained: list[np.ndarray | None],
                          reference: float) -> np.ndarray:
    """(N, len(FEATURES) + len(CONSISTENCY)): the features and the scene consistency."""
    return np.column_stack([x, consistency_features(models, colours, explained, first,
                                                    reference)])


def probabilities(acceptance: Acceptance, hyps: list[Hypothesis],
                  colour: bool = True) -> np.ndarray:
    """(N,) probability that each hypothesis (all of one scene) is a right pose: the
    second stage's, or the first's alone without ``colour`` or any known colour."""
    if not hyps:
        return np.zeros(0)
    x = hypothesis_features(hyps)
    first = acceptance.first.predict_proba(x)[:, 1]
    colours = hypothesis_colours(hyps)
    if not colour or not np.isfinite(colours).all(axis=1).any():
        return first
    return acceptance.second.predict_proba(second_stage_features(
        x, first, [h.model for h in hyps], colours, [h.explained for h in hyps],
        acceptance.reference))[:, 1]


def training_data(settings: AcceptanceSettings) -> list[SceneSamples]:
    """Features and labels (right pose or not) of every refined hypothesis ``PPFPoses``
    weighs on ``settings.scenes`` simulated bins, bin by bin."""
    from cells.evaluation.pose_score import add_s
    from cells.recognition.binpicking import PPFPoses
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import ABSENT, SequentialScheduler
    graph = load_graph(GRAPH, overrides=[f"kinect.scenes={settings.scenes}",
                                         f"kinect.seed={settings.seed}",
                                         "kinect.family=bin", "poses.hypotheses=1",
                                         "poses.refine_top=1", "poses.acceptance=score"])
    ports = ["normals.cloud", "kinect.frame", "kinect.truth", "library.models"]
    with tempfile.TemporaryDirectory() as out:
        run = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                        collect=ports)
    models = run.collected["library.models"][0]
    cell = PPFPoses()
    samples = []
    for cloud, frame, truth in zip(*(run.collected[p] for p in ports[:3])):
        if cloud is ABSENT:
            continue
        hyps = cell.hypotheses(cloud, models, frame)
        right = []
        for h in hyps:
            model = models.by_name(h.model)
            errors = [add_s(model.points[::8], h.pose, o.pose) for o in truth.objects
                      if o.model == h.model]
            right.append(min(errors, default=np.inf) < 0.1 * model.diameter)
        samples.append(SceneSamples(hypothesis_features(hyps), np.array(right, bool),
                                    [h.model for h in hyps], hypothesis_colours(hyps),
                                    [h.explained for h in hyps]))
    return samples


def train(settings: AcceptanceSettings = AcceptanceSettings()) -> Acceptance:
    """Fit both stages on freshly simulated bins (a few minutes)."""
    samples = training_data(settings)

    def fit(xs: list[np.ndarray], part: list[SceneSamples]) -> Any:
        return cached.fit_trees(np.concatenate(xs), np.concatenate([s.y for s in part]),
                                settings.iterations, settings.leaves,
                                settings.learning_rate)

    # first-stage probabilities of each bin from trees fitted on the other folds
    held_out: list[np.ndarray] = [np.zeros(0)] * len(samples)
    for fold in range(settings.folds):
        rest = [s for i, s in enumerate(samples) if i % settings.folds != fold]
        trees = fit([s.x for s in rest], rest)
        for i in range(fold, len(samples), settings.folds):
            if len(samples[i].y):
                held_out[i] = trees.predict_proba(samples[i].x)[:, 1]
    second = fit([second_stage_features(s.x, p, s.models, s.colours, s.explained,
                                        settings.reference)
                  for s, p in zip(samples, held_out)], samples)
    return Acceptance(fit([s.x for s in samples], samples), second, settings.reference)


_SOURCES = ("model_cache.py", "recognition/acceptance.py", "recognition/binpicking.py",
            "recognition/batch.py", "recognition/ppf.py", "recognition/verify.py",
            "recognition/silhouette.py", "recognition/grid_icp.py",
            "recognition/colour.py", "recognition/planar.py", "models/model.py",
            "evaluation/pose_score.py", "sim/kinect_model.py", "sim/render.py",
            "sim/families.py", "sim/scene.py", "sim/meshes.py",
            "../graphs/bin_picking_ppf.yaml")


def load_model(settings: AcceptanceSettings = AcceptanceSettings(),
               quiet: bool = False) -> Acceptance:
    """The trained acceptance: from this process, the cache, or trained now."""
    key = cached.model_key(sorted(asdict(settings).items()), _SOURCES)
    return cached.cached_model(
        "pose-acceptance", key, lambda: train(settings),
        f"training the pose acceptance on {settings.scenes} simulated bins", quiet)
