"""Compiling numba kernels in a helper process while a run starts.

The kernels are compiled on first use and kept in numba's on-disk cache (``cache=True``),
so a fresh install pays for all of them in its first run: seconds each, most of the
first frame. A cell that calls a module's kernels later in the frame starts a
:class:`KernelWarmup` in ``start()``: when the module's kernels are not cached yet, the
helper process compiles them into the cache (the module's ``warm_up()``, its public
functions called on small inputs of the run's types), overlapping the other cells'
start-up and the stages before it on another core; before its first call the cell
waits for its module, whose kernels then load from the cache.

One helper serves every cell of the interpreter and compiles the modules in the order
they are asked for: kernels the modules share (``grid.py``'s) compile once, and the
first module is done as early as one process can do it, where a helper per module would
split the spare core between them. A helper that fails or compiles other signatures
costs nothing but its time: the kernels compile on use as without it.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import threading
from typing import Any

NICENESS = 10  # the helper's scheduling priority below the run's

# the helper: compile each module named on stdin, in turn; name it on stdout when done
HELPER = f"""
import importlib, os, sys
os.nice({NICENESS})
for line in sys.stdin:
    name = line.strip()
    try:
        importlib.import_module(name).warm_up()
    except Exception:
        pass
    print(name, flush=True)
"""


def cached(kernels: tuple[Any, ...]) -> bool:
    """Whether numba's cache holds compiled code of every kernel for its current source
    (an index entry that matches the source's stamp)."""
    try:
        return all(bool(k._cache._cache_file._load_index()) for k in kernels)
    except Exception:  # noqa: BLE001 - numba's cache internals: unknown means not cached
        return False


class _Helper:
    """The helper process, the modules asked of it and those it has compiled, and how
    many cells still use it."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", HELPER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True)
        self.asked: set[str] = set()
        self.done: set[str] = set()
        self.users = 0

    def ask(self, module: str) -> None:
        self.users += 1
        if module in self.asked:
            return
        self.asked.add(module)
        try:
            self.process.stdin.write(module + "\n")
            self.process.stdin.flush()
        except OSError:  # the helper is gone: the kernels compile on use
            self.done.add(module)

    def wait(self, module: str) -> None:
        while module not in self.done:
            line = self.process.stdout.readline()
            if not line:  # the helper ended early
                self.done.add(module)
                break
            self.done.add(line.strip())

    def close(self) -> None:
        """End the helper: killed when it may still compile (a run stopped early; numba
        writes its cache files whole or not at all), else at the end of its input."""
        if self.asked - self.done:
            self.process.kill()
        try:
            self.process.stdin.close()
        except OSError:
            pass
        self.process.wait()
        self.process.stdout.close()


_lock = threading.Lock()
_helper: _Helper | None = None  # while some cell's KernelWarmup uses it


class KernelWarmup:
    """The kernels of ``module`` (its ``KERNELS`` and ``warm_up()``) compiled by the
    helper process unless they are cached; ``wait()`` before the first call, ``stop()``
    when the cell stops."""

    def __init__(self, module: str):
        global _helper
        self.module = module
        self._helper: _Helper | None = None
        if not cached(importlib.import_module(module).KERNELS):
            with _lock:
                if _helper is None:
                    _helper = _Helper()
                _helper.ask(module)
                self._helper = _helper
        self.running = self._helper is not None

    def wait(self) -> None:
        """Until the helper has compiled the module (at once when it was cached)."""
        if self.running:
            with _lock:
                self._helper.wait(self.module)
            self.running = False

    def stop(self) -> None:
        """This cell no longer uses the helper; it ends when no cell does."""
        global _helper
        self.running = False
        with _lock:
            if self._helper is None:
                return
            self._helper.users -= 1
            if not self._helper.users:
                self._helper.close()
                if _helper is self._helper:
                    _helper = None
            self._helper = None
