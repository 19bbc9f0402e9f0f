"""Write per-frame object lists as JSON in the run folder, atomically."""

from __future__ import annotations

import json

from pydantic import Field, field_validator

from cells.sinks.base import FrameFileParams, FrameFileSink
from cells.sinks.paths import check_prefix
from graphkit import Input
from graphkit.atomic import atomic_write_text


class ObjectsJsonWriter(FrameFileSink):
    """Write ``<prefix>NNNNNN.json``: one entry per object (centroid, box, primitive) with
    its recognized class and score when detections are connected."""

    inputs = (Input("objects", list, "ObjectDescription list"),
              Input("detections", list, "Detection per object, same order", default=None))

    class Params(FrameFileParams):
        prefix: str = Field("objects_", description="File name prefix in the run folder.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def process(self, objects: list, detections: list | None) -> None:
        if self.skips():
            return
        entries = []
        for i, obj in enumerate(objects):
            entry = obj.as_dict()
            if detections is not None and i < len(detections):
                det = detections[i]
                entry.update({"class": det.model, "score": float(det.score),
                              "pose": det.pose.tolist()})
            entries.append(entry)
        atomic_write_text(self.frame_path(".json"), json.dumps(entries, indent=1))
        self.advance()
