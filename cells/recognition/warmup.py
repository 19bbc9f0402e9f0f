"""Compiling numba kernels in a helper process while a run starts.

The kernels are compiled on first use and kept in numba's on-disk cache (``cache=True``),
so a fresh install pays for all of them in its first run: seconds each, most of the
first frame. A cell that calls kernel modules later in the frame starts a
:class:`KernelWarmup` in ``start()``: the modules whose kernels are not cached yet are
queued for the helper process, which compiles them into the cache one at a time (a
module's ``warm_up()``: its public functions called on small inputs of the run's types)
on the other core, overlapping the other cells' start-up and the stages before.
The helper takes the module asked for last (the one needed latest). Before its first
call a cell waits: a module the helper has not begun it compiles itself at once (rather
than wait behind the others); while the helper still compiles one of its modules, it
compiles the module asked for first that nobody has begun (another cell's: work that is
due anyway), so both cores compile until the cell can go on.
The kernels then load from the cache.

One helper serves every cell of the interpreter: kernels that modules share
(``grid.py``'s) compile once, and the first module is done as early as one process can
do it, where a helper per module would split the spare core between them. A helper that
fails or compiles other signatures costs nothing but its time: the kernels compile on
use as without it.
"""

from __future__ import annotations

import contextlib
import importlib
import subprocess
import sys
import threading
from typing import Any

NICENESS = 10  # the helper's scheduling priority below the run's

# the helper: says it is ready, then compiles each module named on stdin and says so
HELPER = f"""
import contextlib, importlib, os, sys
os.nice({NICENESS})
print("ready", flush=True)
for line in sys.stdin:
    name = line.strip()
    with contextlib.suppress(Exception):  # (compiled on use instead)
        importlib.import_module(name).warm_up()
    print("done", name, flush=True)
"""


def cached(kernels: tuple[Any, ...]) -> bool:
    """Whether numba's cache holds compiled code of every kernel for its current source
    (an index entry that matches the source's stamp)."""
    try:
        return all(bool(k._cache._cache_file._load_index()) for k in kernels)
    except Exception:  # noqa: BLE001 - numba's cache internals: unknown means not cached
        return False


class _Helper:
    """The helper process, fed one module at a time by a thread that reads its
    replies: the modules queued for it, the one it compiles, those done."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", HELPER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True)
        self.queue: list[str] = []
        self.taken: set[str] = set()
        self.done: set[str] = set()
        self.idle = False
        self.users = 0
        self.changed = threading.Condition()
        self.reader = threading.Thread(target=self._serve, daemon=True)
        self.reader.start()

    def _serve(self) -> None:
        for line in self.process.stdout:
            word, _, name = line.strip().partition(" ")
            with self.changed:
                if word == "done":
                    self.taken.discard(name)
                    self.done.add(name)
                self.idle = True
                self._hand_out()
                self.changed.notify_all()
        with self.changed:  # the helper ended: nothing more comes from it
            self.done |= self.taken | set(self.queue)
            self.taken.clear()
            self.queue.clear()
            self.changed.notify_all()

    def _hand_out(self) -> None:
        # the helper takes the module asked for last (needed latest); a waiting cell
        # takes from the front (needed soonest): neither waits on the other's work
        if self.idle and self.queue:
            name = self.queue.pop()
            self.idle = False
            self.taken.add(name)
            try:
                self.process.stdin.write(name + "\n")
                self.process.stdin.flush()
            except (OSError, ValueError):  # the helper is gone: compiled on use
                self.taken.discard(name)
                self.done.add(name)

    def ask(self, modules: list[str]) -> None:
        with self.changed:
            self.users += 1
            for name in modules:
                if name not in self.done and name not in self.taken and \
                        name not in self.queue:
                    self.queue.append(name)
            self._hand_out()

    def claim(self, modules: list[str]) -> list[str]:
        """Of ``modules``, those not begun by the helper, taken off its queue."""
        with self.changed:
            mine = [m for m in modules if m in self.queue]
            self.queue = [m for m in self.queue if m not in mine]
            return mine

    def claim_other(self, modules: list[str]) -> str | None:
        """While the helper compiles one of ``modules``: the next module it has not
        begun, taken off its queue (None when none is, or all of ``modules`` are done)."""
        with self.changed:
            if self.queue and any(m in self.taken for m in modules):
                return self.queue.pop(0)
            return None

    def wait(self, modules: list[str]) -> None:
        with self.changed:
            while any(m in self.taken for m in modules):
                self.changed.wait()

    def release(self) -> None:
        """One cell less; with none, the helper ends (killed if it still compiles: a
        run stopped early; numba writes its cache files whole or not at all)."""
        with self.changed:
            self.users -= 1
            if self.users:
                return
            self.queue.clear()  # nothing more is handed out
            if self.taken:
                self.process.kill()
            with contextlib.suppress(OSError):  # (the helper is gone already)
                self.process.stdin.close()
        self.process.wait()
        self.reader.join()
        self.process.stdout.close()


_lock = threading.Lock()
_helper: _Helper | None = None  # while some cell's KernelWarmup uses it


SMALL_CAMERA = (64, 48, 58.0, 58.0, 31.5, 23.5)  # Intrinsics of the warm-ups' images


def synthetic_part(n: int = 64) -> tuple[Any, Any, Any]:
    """A small synthetic part for the modules' ``warm_up()``: points (n, 3) within 2 cm,
    their normals (n, 3), and a pose (4, 4) 1 m in front of the camera; float64, seeded."""
    import numpy as np
    pts = np.random.default_rng(0).uniform(-0.02, 0.02, (n, 3))
    pose = np.eye(4)
    pose[2, 3] = 1.0
    return pts, pts / np.linalg.norm(pts, axis=1, keepdims=True), pose


def _warm_up(module: str) -> None:
    """Compile ``module``'s kernels here (as the helper would: a failure only means they
    compile on use)."""
    with contextlib.suppress(Exception):  # (compiled on use instead)
        importlib.import_module(module).warm_up()


class KernelWarmup:
    """The kernels of ``modules`` (each module's ``KERNELS`` and ``warm_up()``) compiled
    by the helper process unless they are cached; ``wait()`` before the first call,
    ``stop()`` when the cell stops."""

    def __init__(self, modules: tuple[str, ...]):
        global _helper
        self.modules = [m for m in modules
                        if not cached(importlib.import_module(m).KERNELS)]
        self._helper: _Helper | None = None
        if self.modules:
            with _lock:
                if _helper is None:
                    _helper = _Helper()
                _helper.ask(self.modules)
                self._helper = _helper

    @property
    def running(self) -> bool:
        """Whether some of the modules are still to be waited for."""
        return bool(self.modules)

    def wait(self) -> None:
        """Until the modules are compiled: those the helper has not begun, here and
        now; then those it has."""
        if not self.modules:
            return
        for name in self._helper.claim(self.modules):
            _warm_up(name)
        while (other := self._helper.claim_other(self.modules)) is not None:
            _warm_up(other)
        self._helper.wait(self.modules)
        self.modules = []

    def stop(self) -> None:
        """This cell no longer uses the helper; it ends when no cell does."""
        global _helper
        self.modules = []
        with _lock:
            if self._helper is None:
                return
            self._helper.release()
            if _helper is self._helper and not self._helper.users:
                _helper = None
            self._helper = None


class CompilesAhead:
    """Mixin of a cell whose kernels (the modules ``kernels``) compile in the helper
    process while the run starts (``KernelWarmup``); ``process`` calls
    ``self._warmup.wait()`` before calling them."""

    kernels: tuple[str, ...]

    def start(self) -> None:
        self._warmup = KernelWarmup(self.kernels)

    def stop(self) -> None:
        self._warmup.stop()
