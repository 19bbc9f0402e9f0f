"""A rich progress bar on stderr for long work (runs, training, evaluations), shown only
when stderr is a terminal and the caller is not quiet: piped or logged output gets
nothing extra."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


class ProgressBar:
    """One task of ``total`` steps (``None``: unknown) drawn on stderr until ``close``."""

    def __init__(self, total: int | None, description: str = "frames"):
        from rich.console import Console
        from rich.progress import Progress
        self._progress = Progress(console=Console(stderr=True), transient=True)
        self._progress.start()
        self._task = self._progress.add_task(description, total=total)

    def advance(self, *_: Any) -> None:
        self._progress.advance(self._task)

    def close(self) -> None:
        self._progress.stop()


def shown(quiet: bool = False) -> bool:
    """Whether a progress bar would be drawn: stderr is a terminal and not ``quiet``."""
    return not quiet and sys.stderr.isatty()


def progress_bar(total: int | None, description: str = "frames",
                 quiet: bool = False) -> ProgressBar | None:
    """A started bar, or ``None`` where none is shown (see ``shown``)."""
    return ProgressBar(total, description) if shown(quiet) else None


@contextmanager
def progress(total: int | None, description: str, quiet: bool = False
             ) -> Iterator[Callable[..., None]]:
    """``with progress(n, "training") as step: … step()``: a bar while the block runs,
    or a ``step`` that does nothing where none is shown."""
    bar = progress_bar(total, description, quiet)
    try:
        yield bar.advance if bar else (lambda *_: None)
    finally:
        if bar:
            bar.close()
