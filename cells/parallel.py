"""Threads inside one cell's ``process``: for work that releases the GIL (numba kernels
compiled ``nogil``, Open3D, scipy's KD-tree queries), spread over the cores.

Results come back in the order of the items, so a cell stays deterministic however many
threads it runs on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def omp_budget() -> int:
    """``OMP_NUM_THREADS`` when set to a number (as Dask workers and batch systems set
    it), else 0: no limit."""
    try:
        return max(0, int(os.environ.get("OMP_NUM_THREADS", "0")))
    except ValueError:
        return 0


def thread_count(requested: int = 0) -> int:
    """``requested`` when positive, else the ``omp_budget``, else the cores of this
    machine."""
    if requested > 0:
        return requested
    return omp_budget() or os.cpu_count() or 1


def thread_map(fn: Callable[[T], R], items: Sequence[T], threads: int) -> list[R]:
    """``[fn(x) for x in items]`` on ``threads`` threads (1: in this thread)."""
    if threads <= 1 or len(items) < 2:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(min(threads, len(items))) as pool:
        return list(pool.map(fn, items))
