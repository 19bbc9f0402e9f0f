"""Write clouds to PCD files in the run folder, one per frame, atomically."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from cells.io.pcd import write_pcd
from cells.sinks.base import FrameFileParams, FrameFileSink
from cells.sinks.paths import check_prefix
from cells.types import PointCloud
from graphkit import Input


class PcdWriter(FrameFileSink):
    """Write each cloud as ``<prefix>NNNNNN.pcd`` in the run's output folder."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3) or unorganized (N, 3) cloud, "
                    "metres; labels, colors and normals are written when present"),)

    class Params(FrameFileParams):
        prefix: str = Field("frame_", description="File name prefix inside the output "
                            "folder (may hold a sub-folder: 'clouds/frame_').")
        encoding: Literal["binary_compressed", "binary", "ascii"] = Field(
            "binary_compressed", description="PCD DATA encoding.")

        _prefix = field_validator("prefix")(classmethod(lambda cls, v: check_prefix(v)))

    def process(self, cloud: PointCloud) -> None:
        if self.skips():
            return
        write_pcd(self.frame_path(".pcd"), cloud, self.params.encoding)
        self.advance()
