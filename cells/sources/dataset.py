"""The ``dataset`` backend: a folder written by ``tools/make_dataset.py``, with truth."""

from __future__ import annotations

from pathlib import Path

from cells.errors import DataError
from cells.sim.dataset import read_frame, read_manifest
from cells.sources.base import FrameSource, Sample


class DatasetSource(FrameSource):
    """Frames 0..count-1 of a dataset folder, each with its ground truth and scene."""

    def __init__(self, path: str | None):
        if path is None:
            raise DataError("the dataset backend needs 'path': a dataset folder")
        self.root = Path(path)
        self._frames = 0

    def open(self) -> None:
        self._frames = int(read_manifest(self.root).get("count", 0))

    def count(self) -> int:
        return self._frames

    def read(self, index: int) -> Sample:
        if index >= self._frames:
            raise IndexError(index)
        frame, cloud, truth = read_frame(self.root, index)
        return Sample(frame, cloud, truth, frame.timestamp)
