"""Score a frame's object labels against its ground truth: the table-top quality metric."""

from __future__ import annotations

from typing import Any

import numpy as np

from cells.evaluation.overlap import overlap_score
from cells.types import GroundTruth
from graphkit import Cell, Input, Output


class SegmentationScore(Cell):
    """Overlap P/R/F and the share of objects with F ≥ 0.75 of one frame's labels against
    the ground truth (Hungarian matching, see ``cells.evaluation.overlap``). Emits
    ``metrics``, which ``graphkit compare`` averages over the frames of each variant."""

    inputs = (Input("labels", np.ndarray, "(H, W) labels: 0 nothing, 1 plane, ≥ 2 objects"),
              Input("truth", GroundTruth | None, "the frame's truth; None on data without "
                    "it (nothing is scored, a warning is given)"))
    outputs = (Output("metrics", dict, "{'F', 'P', 'R', 'f75', 'objects'}: floats in "
                      "[0, 1] and the number of true objects"),)

    def process(self, labels: np.ndarray, truth: GroundTruth | None) -> dict[str, Any]:
        if truth is None:
            self.warn("no ground truth for this frame: not scored")
            return {}
        if labels.shape != truth.labels.shape:
            raise ValueError(f"labels of shape {labels.shape} do not match the truth's "
                             f"{truth.labels.shape}; score full-resolution labels "
                             "(UpsampleLabels)")
        gt = np.where(truth.labels >= 2, truth.labels, 0)
        score = overlap_score(np.where(labels >= 2, labels, 0), gt, truth.labels > 0)
        return {"metrics": score.as_dict()}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        labels = np.array([[0, 1, 2, 2], [0, 1, 2, 3]], np.uint32)
        return [({}, {"labels": labels, "truth": GroundTruth(labels.copy())})]
