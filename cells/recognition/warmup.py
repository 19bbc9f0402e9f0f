"""Compiling a module's numba kernels in a helper process while a run starts.

The kernels are compiled on first use and kept in numba's on-disk cache (``cache=True``),
so a fresh install pays for all of them in its first run: seconds each, most of the
first frame. A cell that calls a module's kernels later in the frame starts a
:class:`KernelWarmup` in ``start()``: when the module's kernels are not cached yet, a
helper process compiles them into the cache (the module's ``warm_up()``, its public
functions called on small inputs of the run's types), overlapping the other cells'
start-up and the stages before it on another core; before its first call the cell
waits for the helper, and its kernels then load from the cache. A helper that fails
or compiles other signatures costs nothing but its time: the kernels compile on use as
without it.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from typing import Any

NICENESS = 10  # the helpers' scheduling priority below the run's


def cached(kernels: tuple[Any, ...]) -> bool:
    """Whether numba's cache holds compiled code of every kernel for its current source
    (an index entry that matches the source's stamp)."""
    try:
        return all(bool(k._cache._cache_file._load_index()) for k in kernels)
    except Exception:  # noqa: BLE001 - numba's cache internals: unknown means not cached
        return False


class KernelWarmup:
    """A helper process compiling the kernels of ``module`` (its ``KERNELS`` and
    ``warm_up()``) unless they are cached; ``wait()`` before the first call."""

    def __init__(self, module: str):
        self.module = module
        self._process: subprocess.Popen | None = None
        if not cached(importlib.import_module(module).KERNELS):
            # at a lower priority: the run itself keeps its core
            self._process = subprocess.Popen(
                [sys.executable, "-c",
                 f"import os; os.nice({NICENESS}); import {module} as m; m.warm_up()"],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)

    @property
    def running(self) -> bool:
        return self._process is not None

    def wait(self) -> None:
        """Until the helper is done (at once when there is none)."""
        if self._process is not None:
            self._process.wait()
            self._process = None

    def stop(self) -> None:
        """End the helper if it still runs (a run stopped early)."""
        if self._process is not None:
            self._process.kill()
            self._process.wait()
            self._process = None
