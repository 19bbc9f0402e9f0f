"""Write clouds to PCD files in the run folder, one per frame, atomically."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from cells.io.pcd import write_pcd
from cells.sinks.paths import check_prefix
from cells.types import PointCloud
from graphkit import Cell, Input, Params


class PcdWriter(Cell):
    """Write each cloud as ``<prefix>NNNNNN.pcd`` in the run's output folder."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3) or unorganized (N, 3) cloud, "
                    "metres; labels, colors and normals are written when present"),)

    class Params(Params):
        prefix: str = Field("frame_", description="File name prefix inside the output "
                            "folder (may hold a sub-folder: 'clouds/frame_').")
        encoding: Literal["binary_compressed", "binary", "ascii"] = Field(
            "binary_compressed", description="PCD DATA encoding.")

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

    def process(self, cloud: PointCloud) -> None:
        name = f"{self.params.prefix}{self._number():06d}.pcd"
        write_pcd(self.context.output_path(name), cloud, self.params.encoding)
        self._frame += 1
