"""Write per-frame object lists as JSON in the run folder, atomically."""

from __future__ import annotations

import json
from typing import Any

from pydantic import Field, field_validator

from cells.sinks.paths import check_prefix

from graphkit import Cell, Input, Params
from graphkit.atomic import atomic_write_text


class ObjectsJsonWriter(Cell):
    """Write ``<prefix>NNNNNN.json``: one entry per object (centroid, box, primitive) with
    its recognized class and score when detections are connected."""

    inputs = (Input("objects", list, "ObjectDescription list"),
              Input("detections", list, "Detection per object, same order", default=None))

    class Params(Params):
        prefix: str = Field("objects_", description="File name prefix in the run folder.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._frame = 0

    def start(self) -> None:
        self._frame = 0

    def _number(self) -> int:
        """The run's frame index (so parallel runs name files alike), else a count."""
        frame = self.context.frame if self.context is not None else -1
        return frame if frame >= 0 else self._frame

    def process(self, objects: list, detections: list | None) -> None:
        entries = []
        for i, obj in enumerate(objects):
            entry = obj.as_dict()
            if detections is not None and i < len(detections):
                det = detections[i]
                entry.update({"class": det.model, "score": float(det.score),
                              "pose": det.pose.tolist()})
            entries.append(entry)
        path = self.context.output_path(f"{self.params.prefix}{self._number():06d}.json")
        atomic_write_text(path, json.dumps(entries, indent=1))
        self._frame += 1
