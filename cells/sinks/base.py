"""What file-writing sinks share: a file name per frame inside the run folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field

from graphkit import Cell, Params


class FrameFileParams(Params):
    """What every per-frame file sink takes besides its own params."""

    every: int = Field(1, ge=0, description="Write every Nth frame (1: all; 0: none, as a "
                       "live run publishing its results may want).")


class FrameFileSink(Cell):
    """Base of sinks that write one file per frame, named ``<prefix>NNNNNN<suffix>``.

    NNNNNN is the run's frame index (so sequential and distributed runs name files alike;
    a count of calls when the cell runs outside a scheduler). Subclasses have a ``prefix``
    param (their ``Params`` derive from :class:`FrameFileParams`), return at once when
    ``self.skips()`` says so, and call ``self.frame_path(suffix)`` then
    ``self.advance()``.
    """

    abstract = True

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._calls = 0

    def start(self) -> None:
        self._calls = 0

    def _number(self) -> int:
        frame = self.context.frame if self.context is not None else -1
        return frame if frame >= 0 else self._calls

    def skips(self) -> bool:
        """Whether this frame is not written (the ``every`` param); counts the call."""
        every = self.params.every
        if every == 1:
            return False
        skip = every == 0 or self._number() % every != 0
        if skip:
            self._calls += 1
        return skip

    def frame_path(self, suffix: str) -> Path:
        number = self._number()
        return self.context.output_path(f"{self.params.prefix}{number:06d}{suffix}")

    def advance(self) -> None:
        self._calls += 1
