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
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cells import model_cache as cached
from cells.recognition.silhouette import CUES
from cells.recognition.verify import Hypothesis

TRAIN_SEED = 7000
FEATURES = ("score", "explained", "facing", "conflicts", "clutter", "conflict share",
            "clutter share", "explained share", "distance (m)", *CUES)
GRAPH = Path(__file__).resolve().parents[2] / "graphs" / "bin_picking_ppf.yaml"


@dataclass(frozen=True)
class AcceptanceSettings:
    """What the acceptance is trained on and how (part of the cache key)."""

    scenes: int = 30
    seed: int = TRAIN_SEED
    iterations: int = 200
    leaves: int = 15
    learning_rate: float = 0.05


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


def probabilities(model: Any, hyps: list[Hypothesis]) -> np.ndarray:
    """(N,) probability that each hypothesis is a right pose."""
    if not hyps:
        return np.zeros(0)
    return model.predict_proba(hypothesis_features(hyps))[:, 1]


def training_data(settings: AcceptanceSettings) -> tuple[np.ndarray, np.ndarray]:
    """Features and labels (right pose or not) of every refined hypothesis ``PPFPoses``
    weighs on ``settings.scenes`` simulated bins."""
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
    x, y = [], []
    for cloud, frame, truth in zip(*(run.collected[p] for p in ports[:3])):
        if cloud is ABSENT:
            continue
        hyps = cell.hypotheses(cloud, models, frame)
        x.append(hypothesis_features(hyps))
        for h in hyps:
            model = models.by_name(h.model)
            errors = [add_s(model.points[::8], h.pose, o.pose) for o in truth.objects
                      if o.model == h.model]
            y.append(min(errors, default=np.inf) < 0.1 * model.diameter)
    return np.concatenate(x), np.array(y, bool)


def train(settings: AcceptanceSettings = AcceptanceSettings()) -> Any:
    """Fit the acceptance on freshly simulated bins (a few minutes)."""
    x, y = training_data(settings)
    return cached.fit_trees(x, y, settings.iterations, settings.leaves,
                            settings.learning_rate)


_SOURCES = ("model_cache.py", "recognition/acceptance.py", "recognition/binpicking.py",
            "recognition/batch.py", "recognition/ppf.py", "recognition/verify.py",
            "recognition/silhouette.py", "recognition/grid_icp.py",
            "evaluation/pose_score.py", "sim/kinect_model.py", "sim/render.py",
            "sim/families.py", "sim/scene.py", "sim/meshes.py",
            "../graphs/bin_picking_ppf.yaml")


def load_model(settings: AcceptanceSettings = AcceptanceSettings(),
               quiet: bool = False) -> Any:
    """The trained acceptance: from this process, the cache, or trained now."""
    key = cached.model_key(sorted(asdict(settings).items()), _SOURCES)
    return cached.cached_model(
        "pose-acceptance", key, lambda: train(settings),
        f"training the pose acceptance on {settings.scenes} simulated bins", quiet)
