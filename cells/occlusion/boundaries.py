"""``ClassifyBoundaries``: each object's boundary pixels as true contour, occluded or missing
data, by the rules (``rules.py``, whose doc says how) or by the learned trees that decide
the pixels the rules find (``learned.py``)."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from cells.occlusion.codes import Boundaries
from cells.occlusion.learned import classify_learned, load_model
from cells.occlusion.rules import BoundaryRules, classify_boundaries
from cells.types import PointCloud
from graphkit import Cell, Input, Output


class ClassifyBoundaries(Cell):
    """Each object's boundary pixels as true contour, occluded or missing data, in the
    organized frame (see the module doc)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"))
    outputs = (Output("boundaries", Boundaries, "class image (0 none, 1 contour, "
                      "2 occluded, 3 missing) and the objects they belong to"),
               Output("summary", list, "per object: label and pixels of each class"))

    class Params(BoundaryRules):
        method: Literal["rules", "learned"] = Field(
            "learned", description="'learned': trees trained on simulated scenes decide "
            "each boundary pixel the rules find, where the measured depth does not speak "
            "against them (cells/occlusion/learned.py; shipped trained, "
            "cells/trained/); 'rules': the rules above alone.")

    def start(self) -> None:
        self._model = None
        if self.params.method == "learned":
            self._model = load_model()

    def process(self, cloud: PointCloud, labels: np.ndarray) -> dict[str, Any]:
        if not cloud.organized or labels.shape != cloud.shape:
            self.warn(f"needs an organized cloud and labels of its shape; got "
                      f"{cloud.shape} and {labels.shape}: no boundaries")
            shape = labels.shape if labels.ndim == 2 else (0, 0)
            empty = Boundaries(np.zeros(shape, np.uint8), np.zeros(shape, np.int64))
            return {"boundaries": empty, "summary": []}
        rules = self.params.model_dump(exclude={"method", "registered"})
        registered = self.params.registered
        if self.params.method == "learned":
            b = classify_learned(cloud.points, labels, self._model, registered, **rules)
        else:
            b = classify_boundaries(cloud.points, labels, registered=registered, **rules)
        return {"boundaries": b, "summary": b.summary()}
