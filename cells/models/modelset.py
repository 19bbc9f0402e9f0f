"""What the bin-picking cells pass each other: the model set and keypoint features."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cells.models.model import Model


@dataclass(eq=False)
class Features:
    """Points (N, 3) m and unit normals (N, 3) of a scene or model; keypoint indices (K,);
    descriptors (K, D) and local reference frames (K, 3, 3, rows x y z) once described.
    ``recipe`` names how they were made (cells and params), the key of the model cache."""

    points: np.ndarray
    normals: np.ndarray
    keypoints: np.ndarray
    descriptors: np.ndarray | None = None
    frames: np.ndarray | None = None
    recipe: dict[str, Any] = field(default_factory=dict)

    @property
    def keypoint_xyz(self) -> np.ndarray:
        return self.points[self.keypoints]

    def __repr__(self) -> str:
        d = "" if self.descriptors is None else f", descriptors {self.descriptors.shape}"
        return f"Features({len(self.points)} points, {len(self.keypoints)} keypoints{d})"


@dataclass(eq=False)
class ModelSet:
    """The models to recognize, and the model database they came from (or None), which
    keeps their features across runs. A value that flows along edges: cells keep their
    own memo of what they computed from it (``cached``), never write into it."""

    models: list[Model]
    db: Any = None  # a cells.models.db.ModelDB, or None

    def __iter__(self):
        return iter(self.models)

    def __len__(self) -> int:
        return len(self.models)

    def by_name(self, name: str) -> Model:
        for m in self.models:
            if m.name == name:
                return m
        raise KeyError(name)

    def cached(self, model: str, recipe: dict[str, Any],
               compute: Callable[[], dict[str, np.ndarray]],
               memo: dict[tuple[str, str], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """Arrays computed for ``model`` by ``recipe``: from the calling cell's ``memo``,
        else from the database, else ``compute()``d and stored in both."""
        key = (model, json.dumps(recipe, sort_keys=True))
        found = memo.get(key)
        if found is None and self.db is not None:
            found = self.db.features(model, "recipe", recipe)
        if found is None:
            found = compute()
            if self.db is not None:
                self.db.store_features(model, "recipe", recipe, found)
        memo[key] = found
        return found

    def __repr__(self) -> str:
        return f"ModelSet({', '.join(m.name for m in self.models)})"
