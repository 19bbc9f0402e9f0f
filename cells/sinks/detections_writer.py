"""Write per-frame 6D detections as JSON in the run folder, atomically."""

from __future__ import annotations

import json

from pydantic import Field, field_validator

from cells.sinks.base import FrameFileParams, FrameFileSink
from cells.sinks.paths import check_prefix
from graphkit import Input
from graphkit.atomic import atomic_write_text


class DetectionsJsonWriter(FrameFileSink):
    """Write ``<prefix>NNNNNN.json``: a list of {model, pose (4×4, camera frame, metres),
    score} per frame."""

    inputs = (Input("detections", list, "Detection list"),)

    class Params(FrameFileParams):
        prefix: str = Field("detections_", description="File name prefix in the run "
                            "folder.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def process(self, detections: list) -> None:
        if self.skips():
            return
        atomic_write_text(self.frame_path(".json"),
                          json.dumps([d.as_dict() for d in detections], indent=1))
        self.advance()
