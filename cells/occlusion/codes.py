"""The boundary classes of the occlusion room and the :class:`Boundaries` they come in:
0 none, 1 true contour, 2 occluded, 3 missing data; the four image directions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

NONE, CONTOUR, OCCLUDED, MISSING = 0, 1, 2, 3
CLASS_NAMES = {CONTOUR: "contour", OCCLUDED: "occluded", MISSING: "missing"}
PRIORITY = np.array([0, 1, 3, 2])  # NONE < CONTOUR < MISSING < OCCLUDED
DIRECTIONS = ((0, 1), (0, -1), (1, 0), (-1, 0))


@dataclass(eq=False)
class Boundaries:
    """Classified object boundaries of one organized frame.

    classes : uint8 (H, W): 0 not a boundary, 1 contour, 2 occluded, 3 missing.
    objects : the object labels (H, W) the boundaries belong to (≥ 2 objects).
    colour_strips : bool (H, W) or None: in a cloud registered to the colour camera, the
    pixels found missing because they border a strip beside a nearer edge that only the
    colour camera sees (the object goes on under it); None for the other kinds of cloud.
    """

    classes: np.ndarray
    objects: np.ndarray
    colour_strips: np.ndarray | None = None

    def summary(self) -> list[dict[str, Any]]:
        """Per object: label and the pixel count of each class."""
        out = []
        for label in np.unique(self.objects[self.classes > 0]):
            c = self.classes[self.objects == label]
            out.append({"label": int(label), **{name: int((c == k).sum())
                                                for k, name in CLASS_NAMES.items()}})
        return out

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import image_preview
        return {"title": "boundaries: 1 contour, 2 occluded, 3 missing",
                **image_preview(self.classes.astype(np.uint32), "labels")}
