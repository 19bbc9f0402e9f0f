"""Training the pose acceptance (``acceptance.py``) on simulated bins against their true
poses, and scoring it on bins held out from training: of the simulator's parts (the
shipped model, ``tools/train_models.py``), or of a model database's own models (stored in
that database, ``graphkit models train``).

Only those two commands run this (it runs the bin-picking graph and taps the hypotheses
its acceptance weighs, so no cell imports it); the cells read the result.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cells import artifacts
from cells.errors import DataError
from cells.recognition.acceptance import (
    NAME,
    Acceptance,
    hypothesis_colours,
    hypothesis_features,
    probabilities,
    second_stage_features,
)

TRAIN_SEED = 7000  # tools/eval_poses.py scores seeds 5000 on
HELD_OUT_SEED = 7500
GRAPH = "graphs/bin_picking_ppf.yaml"
RETRAIN = f"python tools/train_models.py {NAME}"
SOURCES = ("recognition/acceptance.py", "binpicking/training.py", "binpicking/scene.py",
           "binpicking/proposals.py", "binpicking/refinement.py", "binpicking/library.py",
           "recognition/refine.py", "recognition/batch.py",
           "recognition/ppf.py", "recognition/verify.py", "recognition/silhouette.py",
           "recognition/grid_icp.py", "recognition/colour.py", "recognition/planar.py",
           "models/model.py", "models/modelset.py", "models/sets.py",
           "segmentation/cells.py", "geometry/plane.py", "geometry/image.py",
           "evaluation/pose_score.py", "sim/kinect_model.py", "sim/render.py",
           "sim/families.py", "sim/build.py", "sim/scene.py", "sim/meshes.py", "sim/parts.py",
           "sim/model_parts.py", GRAPH, "graphs/ppf_poses.yaml")
HYPOTHESES = "poses/cues.hypotheses"  # what the acceptance weighs: refined, with cues


@dataclass(frozen=True)
class AcceptanceSettings:
    """What the acceptance is trained on and how (part of the data key)."""

    scenes: int = 180
    seed: int = TRAIN_SEED
    iterations: int = 200
    leaves: int = 15
    learning_rate: float = 0.05
    folds: int = 5
    reference: float = 0.5  # first-stage probability of a colour reference
    held_out: int = 20  # bins from HELD_OUT_SEED scored for the card


@dataclass
class SceneSamples:
    """One bin: the features of its refined hypotheses and what the second stage needs."""

    x: np.ndarray  # (N, len(FEATURES))
    y: np.ndarray  # (N,) right pose or not
    models: list[str]
    colours: np.ndarray  # (N, 3) chromaticity
    explained: list[np.ndarray | None]
    hypotheses: list[Any]


def training_data(settings: AcceptanceSettings, seed: int | None = None,
                  scenes: int | None = None,
                  progress: Callable[[], None] = lambda: None,
                  db: str | None = None) -> list[SceneSamples]:
    """Features and labels (right pose or not) of every hypothesis the acceptance
    weighs (``HYPOTHESES``, tapped from the run) on ``scenes`` simulated bins from
    ``seed`` (default: the settings'), of the simulator's parts or of the models of the
    database ``db``; ``progress`` is called after each bin."""
    from cells.evaluation.pose_score import add_s
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import ABSENT, SequentialScheduler
    scenes = settings.scenes if scenes is None else scenes
    seed = settings.seed if seed is None else seed
    overrides = [f"kinect.scenes={scenes}", f"kinect.seed={seed}", "kinect.family=bin",
                 "poses/accept.method=score"]  # the acceptance being trained: not read
    if db is not None:
        overrides.append(f"kinect.bin_models={db}")
    graph = load_graph(artifacts.source_path(GRAPH), overrides=overrides,
                       args=None if db is None else {"models": db})
    ports = [HYPOTHESES, "kinect.truth", "library.models"]
    with tempfile.TemporaryDirectory() as out:
        run = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                        collect=ports, on_frame=lambda *_: progress())
    models = {m.name: m for m in run.collected["library.models"][0]}
    samples = []
    for found, truth in zip(run.collected[HYPOTHESES], run.collected["kinect.truth"]):
        if found is ABSENT:
            continue
        hyps = list(found)
        right = []
        for h in hyps:
            model = models[h.model]
            errors = [add_s(model.points[::8], h.pose, o.pose) for o in truth.objects
                      if o.model == h.model]
            right.append(min(errors, default=np.inf) < 0.1 * model.diameter)
        samples.append(SceneSamples(hypothesis_features(hyps), np.array(right, bool),
                                    [h.model for h in hyps], hypothesis_colours(hyps),
                                    [h.explained for h in hyps], hyps))
    return samples


def fit(settings: AcceptanceSettings, samples: list[SceneSamples]) -> Acceptance:
    """Both stages fitted to ``samples``; the second sees first-stage probabilities of
    each bin from trees fitted on the other folds, as it will on new bins."""

    def trees(xs: list[np.ndarray], part: list[SceneSamples]) -> Any:
        return artifacts.fit_trees(np.concatenate(xs), np.concatenate([s.y for s in part]),
                                   settings.iterations, settings.leaves,
                                   settings.learning_rate)

    held_out: list[np.ndarray] = [np.zeros(0)] * len(samples)
    for fold in range(min(settings.folds, len(samples))):
        rest = [s for i, s in enumerate(samples) if i % settings.folds != fold]
        labels = np.concatenate([s.y for s in rest]) if rest else np.zeros(0, bool)
        if 0 < labels.sum() < len(labels):
            first = trees([s.x for s in rest], rest)
        else:  # a small training: the other folds hold one class, or nothing
            first = trees([s.x for s in samples], samples)
        for i in range(fold, len(samples), settings.folds):
            if len(samples[i].y):
                held_out[i] = first.predict_proba(samples[i].x)[:, 1]
    second = trees([second_stage_features(s.x, p, s.models, s.colours, s.explained,
                                          settings.reference)
                    for s, p in zip(samples, held_out)], samples)
    return Acceptance(trees([s.x for s in samples], samples), second, settings.reference)


def held_out_scores(acceptance: Acceptance, samples: list[SceneSamples]) -> dict[str, Any]:
    """ROC AUC of the verification score alone, the first stage and both stages, on
    bins the acceptance was not trained on."""
    from sklearn.metrics import roc_auc_score
    y = np.concatenate([s.y for s in samples]) if samples else np.zeros(0, bool)
    if not len(y):  # the held-out bins gave no hypothesis to score
        return {"hypotheses": 0, "right": 0, "auc_score": None, "auc_first_stage": None,
                "auc_both_stages": None}
    x = np.concatenate([s.x for s in samples])
    first = acceptance.first.predict_proba(x)[:, 1]
    both = np.concatenate([probabilities(acceptance, s.hypotheses) for s in samples])

    def auc(score: np.ndarray) -> float | None:  # None: the bins hold one class only
        return round(float(roc_auc_score(y, score)), 4) if 0 < y.sum() < len(y) else None
    return {"hypotheses": len(y), "right": int(y.sum()), "auc_score": auc(x[:, 0]),
            "auc_first_stage": auc(first), "auc_both_stages": auc(both)}


def data_key(settings: AcceptanceSettings = AcceptanceSettings()) -> str:
    """Hash of the settings and the source of the modules that shape the data."""
    return artifacts.data_key(asdict(settings), SOURCES)


def train(settings: AcceptanceSettings = AcceptanceSettings(),
          progress: Callable[[], None] = lambda: None, db: str | None = None
          ) -> tuple[dict[str, Any], artifacts.Card]:
    """Fit both stages on freshly simulated bins (of the simulator's parts, or of the
    database ``db``'s models), score them on held-out bins; the stages as the dict
    ``{"first": …, "second": …}`` that is kept, and its card (the data key is taken
    first: it names the code the data came from)."""
    key = data_key(settings)
    models_key, of = "", "the simulator's parts"
    if db is not None:
        from cells.models.db import ModelDB
        store = ModelDB(db, create=False)
        try:
            models_key, names = store.models_key(), store.names()
        finally:
            store.close()
        of = f"{db}'s models ({', '.join(names)})"
    samples = training_data(settings, progress=progress, db=db)
    right = int(sum(s.y.sum() for s in samples))
    total = sum(len(s.y) for s in samples)
    if not 0 < right < total:
        raise DataError(f"{settings.scenes} simulated bins gave {total} hypotheses, "
                        f"{right} of them right: nothing to tell apart; train on more "
                        f"bins")
    acceptance = fit(settings, samples)
    held_out = training_data(settings, HELD_OUT_SEED, settings.held_out, progress, db)
    scores = held_out_scores(acceptance, held_out)
    scores["bins"] = (f"bin seeds {HELD_OUT_SEED}.."
                      f"{HELD_OUT_SEED + settings.held_out - 1}")
    card = artifacts.Card(
        name=NAME, settings=asdict(settings), data_key=key,
        retrain=RETRAIN if db is None else train_command(db),
        trained_on=f"{settings.scenes} simulated bins of {of} from seed {settings.seed}",
        scores=scores, models_key=models_key)
    return {"first": acceptance.first, "second": acceptance.second}, card


def train_command(db: str) -> str:
    """The command that trains the acceptance of the database ``db``."""
    return f"graphkit models train --db {db}"


def train_database(db: str, settings: AcceptanceSettings = AcceptanceSettings(),
                   progress: Callable[[], None] = lambda: None) -> artifacts.Card:
    """Train the acceptance on simulated bins of the database ``db``'s models and store
    it there (``ModelDB.store_trained``) with its card; the card."""
    from cells.models.db import ModelDB
    stages, card = train(settings, progress, db)
    artifacts.stamp(card)
    store = ModelDB(db, create=False)
    try:
        if store.models_key() != card.models_key:
            raise artifacts.StaleModel(f"{db}: its models changed while training; train "
                                       f"again with `{train_command(db)}`")
        store.store_trained(NAME, asdict(card), artifacts.dumps(stages))
    finally:
        store.close()
    return card
