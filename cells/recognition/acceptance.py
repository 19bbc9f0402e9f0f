"""A learned acceptance of refined pose hypotheses: gradient-boosted trees on each
hypothesis' verification counts, trained on simulated bins against their true poses.

The verification score ``(explained − conflicts) / facing`` alone ranks a right pose of a
half-hidden flat part below a wrong pose lying on another part's face all too often
(the held-out scores are on the cards, ``cells/trained/``). The trees see the counts behind it separately — explained
scene points, camera-facing model points, conflicts, the clutter cue, their shares, the
distance, and the pixel-level silhouette cues of ``silhouette.py`` (does the depth image
jump at the posed part's outline?) — and give the probability that the pose is within
ADD-S 0.1 of the diameter of a true one. They are model-agnostic (no part names), so
they serve any model database, and are best trained on its own parts (``graphkit models
train``). Trained on bins of seeds disjoint from the ones ``tools/eval_poses.py`` scores
(``cells/binpicking/training.py``) and shipped as a file of the package
(``cells/artifacts.py``); nothing trains at run time. scikit-learn's
``HistGradientBoostingClassifier``.

A second stage weighs each hypothesis against the rest of its scene: its first-stage
probability and how its colour agrees with the confident hypotheses of its own model and
of the others (``colour.consistency_features``: parts of one kind look alike in a bin).
Its training sees first-stage probabilities of bins the first stage was not fitted on
(``folds``-fold by scene), as it will on new bins. Scenes without colour get the first
stage alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cells import artifacts
from cells.recognition.colour import consistency_features
from cells.recognition.silhouette import CUES
from cells.recognition.verify import Hypothesis

FEATURES = ("score", "explained", "facing", "conflicts", "clutter", "conflict share",
            "clutter share", "explained share", "distance (m)", *CUES)


@dataclass
class Acceptance:
    """The trained stages: ``first`` on ``FEATURES``, ``second`` on ``FEATURES`` and
    ``colour.CONSISTENCY``."""

    first: Any
    second: Any
    reference: float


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


NAME = "pose-acceptance"


def load_model() -> Acceptance:
    """The shipped acceptance (``cells/trained/pose-acceptance.skops``), trained on the
    simulator's parts, read once per process; ``tools/train_models.py pose-acceptance``
    makes it (``cells/binpicking/training.py``)."""
    stages, card = artifacts.load(NAME)
    return Acceptance(stages["first"], stages["second"], card.settings["reference"])


def for_database(db: Any) -> tuple[Acceptance, str | None]:
    """The acceptance trained on the models of the model database ``db`` (a ``ModelDB``;
    None: the simulator's parts, the shipped one) and a warning, or None. A database
    with no trained acceptance, or one trained on other models than it now holds, gets
    the shipped one and a warning naming ``graphkit models train``."""
    if db is None:
        return load_model(), None
    train = f"graphkit models train --db {db.path}"
    found = db.trained(NAME)
    if found is None:
        return load_model(), (f"{db.path}: no pose acceptance trained on its models; "
                              f"using the one trained on the simulator's parts (train "
                              f"yours: {train})")
    card, data = found
    if not db.trained_on_these(card):
        return load_model(), (f"{db.path}: its pose acceptance is stale (trained on other "
                              f"models than it now holds); using the one trained on the "
                              f"simulator's parts (train again: {train})")
    stages = artifacts.loads(data, f"{db.path}: trained model '{NAME}'", train)
    try:
        return Acceptance(stages["first"], stages["second"],
                          card["settings"]["reference"]), None
    except (KeyError, TypeError) as err:
        raise artifacts.DataError(f"{db.path}: trained model '{NAME}' lacks {err}; train "
                                  f"again with `{train}`") from None
