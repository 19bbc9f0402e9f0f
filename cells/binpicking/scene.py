"""What the pose stages pass each other: the indexed scene and the pose hypotheses.

``IndexScene`` builds a :class:`PoseScene` once per frame (finite points with normals, a
KD-tree over them, their chromaticity, the depth image's lookups); every later stage of
``graphs/ppf_poses.yaml`` reads it. :class:`Hypotheses` are the poses a stage proposes,
screens, refines or weighs; each stage returns new ones and leaves its input as it was.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from cells.recognition.verify import Hypothesis
from cells.types import Intrinsics, PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params


@dataclass(eq=False)
class Hypotheses:
    """Pose hypotheses of one frame, in order: model name, (4, 4) pose model → camera
    (metres), and what the stage that made them measured (score, explained points,
    counts, silhouette cues, colour; see ``verify.Hypothesis``)."""

    items: list[Hypothesis] = field(default_factory=list)

    def __iter__(self) -> Iterator[Hypothesis]:
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def of(self, model: str) -> list[Hypothesis]:
        """The hypotheses of one model, in order."""
        return [h for h in self.items if h.model == model]

    def __repr__(self) -> str:
        models = sorted({h.model for h in self.items})
        return f"Hypotheses({len(self.items)} of {', '.join(models) or 'no model'})"


class PoseScene:
    """A scene indexed for the pose stages: ``points`` and unit ``normals`` (N, 3)
    float64, camera frame, metres; ``chroma`` (N, 3) chromaticity or None; ``depth``
    (H, W) and ``intrinsics`` of the frame, or None; and built from them once, ``tree``
    (a KD-tree of the points), ``mask`` (the pixels the points cover) and
    ``association`` (the scene point at a pixel, for projective ICP; None when
    ``association`` is 'nearest' or there is no image). Equal when their data are."""

    tap_suffix: ClassVar[str] = ".npz"

    def __init__(self, points: np.ndarray, normals: np.ndarray, chroma: np.ndarray | None,
                 depth: np.ndarray | None, intrinsics: Intrinsics | None,
                 association: Literal["projective", "nearest"] = "projective"):
        from scipy.spatial import cKDTree

        from cells.recognition.batch import ProjectiveAssociation, scene_mask
        self.points, self.normals, self.chroma = points, normals, chroma
        self.depth, self.intrinsics, self.association_kind = depth, intrinsics, association
        self.tree = cKDTree(points)
        self.mask = self.association = None
        if depth is not None and intrinsics is not None:
            self.mask = scene_mask(points, intrinsics, depth.shape)
            if association == "projective":
                self.association = ProjectiveAssociation(points, intrinsics, depth.shape)

    def __len__(self) -> int:
        return len(self.points)

    def _data(self) -> tuple[Any, ...]:
        return (self.points, self.normals, self.chroma, self.depth, self.intrinsics,
                self.association_kind)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PoseScene):
            return NotImplemented
        return all(a is b or (a is not None and b is not None and
                              (np.array_equal(a, b, equal_nan=True)
                               if isinstance(a, np.ndarray) else a == b))
                   for a, b in zip(self._data(), other._data()))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        image = "" if self.depth is None else f", depth {self.depth.shape}"
        return f"PoseScene({len(self.points)} points{image})"

    def save_tap(self, path: str | Path) -> None:
        """NPZ of the data (the indexes are rebuilt on loading)."""
        arrays = {"points": self.points, "normals": self.normals,
                  "association": np.array(self.association_kind)}
        if self.chroma is not None:
            arrays["chroma"] = self.chroma
        if self.depth is not None and self.intrinsics is not None:
            i = self.intrinsics
            arrays["depth"] = self.depth
            arrays["intrinsics"] = np.array([i.width, i.height, i.fx, i.fy, i.cx, i.cy])
        np.savez_compressed(path, **arrays)

    @classmethod
    def load_tap(cls, path: str | Path) -> PoseScene:
        with np.load(path, allow_pickle=False) as z:
            intr = None
            if "intrinsics" in z:
                w, h, fx, fy, cx, cy = z["intrinsics"].tolist()
                intr = Intrinsics(int(w), int(h), fx, fy, cx, cy)
            return cls(z["points"], z["normals"], z.get("chroma"), z.get("depth"), intr,
                       str(z["association"]))  # type: ignore[arg-type]


class IndexScene(Cell):
    """The scene the pose stages share, indexed once a frame: its finite points with
    normals, their KD-tree and chromaticity, and the depth image's pixel lookups."""

    inputs = (Input("cloud", PointCloud, "scene with normals (and colours), camera frame, "
                    "m"),
              Input("frame", RGBDFrame | None, "depth and intrinsics for the image-based "
                    "scores and projective ICP; None: KD-tree scores only", default=None))
    outputs = (Output("scene", PoseScene, "the indexed scene"),)

    class Params(Params):
        association: Literal["projective", "nearest"] = Field(
            "projective", description="Partners of the batched point-to-plane steps "
            "(ScreenPoses): the scene point at each model point's pixel ('projective', "
            "with the depth image), or the nearest one (a KD-tree query).")

    def process(self, cloud: PointCloud, frame: RGBDFrame | None) -> dict[str, Any]:
        from cells.features.local_cells import scene_arrays
        from cells.recognition.colour import scene_chromaticity
        if len(cloud) == 0:  # nothing seen: a scene no stage proposes a pose in
            points = normals = np.zeros((0, 3))
            chroma = None
        else:
            points, normals = scene_arrays(cloud)
            chroma = scene_chromaticity(cloud)
        depth = intr = None
        if frame is not None:
            depth, intr = frame.depth, frame.intrinsics
        return {"scene": PoseScene(points, normals, chroma, depth, intr,
                                   self.params.association)}
