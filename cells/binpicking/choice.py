"""The pose stages that decide: the acceptance (learned, or the verification score) and
the greedy choice of a consistent set of detections."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

import numpy as np
from pydantic import Field

from cells.binpicking.scene import Hypotheses
from cells.models.modelset import ModelSet
from cells.recognition.verify import Hypothesis, select
from cells.types import Detection
from graphkit import Cell, Input, Output, Params


class AcceptPoses(Cell):
    """How right each hypothesis is. 'learned': the probability that its pose is right,
    from trees trained on simulated bins of the model database's own parts (``graphkit
    models train``; the simulator's parts: shipped in cells/trained/) on its
    verification counts and silhouette cues, then its colour against the scene's
    confident hypotheses (``recognition/acceptance.py``); a database with none, or a
    stale one, gets the shipped trees and one warning. 'score': the verification score
    as it is."""

    inputs = (Input("models", ModelSet, "the models (their database names the trained "
                    "acceptance)"),
              Input("hypotheses", Hypotheses, "refined hypotheses with their cues"))
    outputs = (Output("hypotheses", Hypotheses, "the same, score: the probability of a "
                      "right pose ('learned') or the verification score ('score')"),)

    class Params(Params):
        method: Literal["learned", "score"] = Field("learned", description="'learned' "
                                                    "trees, or the verification score.")
        colour_consistency: bool = Field(True, description="The learned acceptance also "
                                         "weighs how each hypothesis' colour agrees with "
                                         "the scene's confident ones (parts of one model "
                                         "look alike); off where they do not.")

    def start(self) -> None:
        self._acceptances: dict[str, Any] = {}  # database path → its trees, this run
        if self.params.method == "learned":
            # scikit-learn and skops take seconds to import on a cold start: on a thread
            # now, overlapping the stages before this one (the first process joins it)
            import threading
            self._imports = threading.Thread(target=_import_tree_readers, daemon=True)
            self._imports.start()

    def process(self, models: ModelSet, hypotheses: Hypotheses) -> dict[str, Any]:
        if self.params.method == "score":
            return {"hypotheses": hypotheses}
        self._imports.join()
        from cells.recognition.acceptance import probabilities
        items = list(hypotheses)
        weighed = probabilities(self._acceptance(models), items,
                                self.params.colour_consistency)
        return {"hypotheses": Hypotheses([replace(h, score=float(prob))
                                          for h, prob in zip(items, weighed)])}

    def _acceptance(self, models: ModelSet) -> Any:
        """The trees of ``models``' database, read once a run."""
        key = str(models.db.path) if models.db is not None else ""
        if key not in self._acceptances:
            from cells.recognition.acceptance import for_database
            self._acceptances[key], warning = for_database(models.db)
            if warning:
                self.warn(warning)
        return self._acceptances[key]


def _import_tree_readers() -> None:
    """Import what reading and evaluating the trees takes (a failed import fails again,
    located, where the trees are read)."""
    import contextlib
    with contextlib.suppress(Exception):  # (reported by the import in for_database)
        import sklearn.ensemble  # noqa: F401
        import skops.io  # noqa: F401


class SelectPoses(Cell):
    """The consistent set of accepted hypotheses, chosen greedily (best first): each
    above ``min_score``, explaining at least ``min_explained`` scene points, of which at
    most ``max_overlap`` belong to one chosen before."""

    inputs = (Input("hypotheses", Hypotheses, "weighed hypotheses (AcceptPoses)"),)
    outputs = (Output("detections", list, "Detection per chosen object: model, pose "
                      "(4, 4) model -> camera in metres, score in [0, 1]"),)

    class Params(Params):
        min_score: float = Field(0.4, description="Smallest accepted score (a "
                                 "probability for the learned acceptance; about 0.62 for "
                                 "the verification score).")
        min_explained: int = Field(30, ge=1, description="Fewest scene points an "
                                   "accepted hypothesis explains.")
        max_overlap: float = Field(0.3, ge=0, le=1, description="Largest share of its "
                                   "explained points another accepted object may hold.")
        rank: Literal["expected_points", "score"] = Field(
            "expected_points", description="Order of the greedy choice: "
            "'expected_points', score × explained scene points, so of two rival poses on "
            "one part about as probable, the one explaining more of what is seen comes "
            "first (a rival is often the part turned over); 'score' alone.")

    def process(self, hypotheses: Hypotheses) -> dict[str, Any]:
        p = self.params
        chosen = select(list(hypotheses), p.min_score, p.min_explained, p.max_overlap,
                        rank=expected_points if p.rank == "expected_points" else None)
        return {"detections": [Detection(h.model, h.pose, float(np.clip(h.score, 0, 1)))
                               for h in chosen]}


def expected_points(h: Hypothesis) -> float:
    """A hypothesis' expected count of rightly explained scene points: its score (a
    probability) × the points it explains."""
    return h.score * (len(h.explained) if h.explained is not None else 0)
