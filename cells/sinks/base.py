"""What file-writing sinks share: a file name per frame inside the run folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from graphkit import Cell


class FrameFileSink(Cell):
    """Base of sinks that write one file per frame, named ``<prefix>NNNNNN<suffix>``.

    NNNNNN is the run's frame index (so sequential and distributed runs name files alike;
    a count of calls when the cell runs outside a scheduler). Subclasses have a ``prefix``
    param and call ``self.frame_path(suffix)`` then ``self.advance()``.
    """

    abstract = True

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._calls = 0

    def start(self) -> None:
        self._calls = 0

    def frame_path(self, suffix: str) -> Path:
        frame = self.context.frame if self.context is not None else -1
        number = frame if frame >= 0 else self._calls
        return self.context.output_path(f"{self.params.prefix}{number:06d}{suffix}")

    def advance(self) -> None:
        self._calls += 1
