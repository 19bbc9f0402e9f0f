"""A second stand-in kernel module for the warm-up tests (``warmup_probe``'s twin,
writing to ``WARMUP_PROBE_OTHER``, at once)."""

import os

from tests.cells.recognition.warmup_probe import KERNELS  # noqa: F401 - never cached


def warm_up() -> None:
    with open(os.environ["WARMUP_PROBE_OTHER"], "a") as f:
        f.write(f"{os.getpid()}\n")
