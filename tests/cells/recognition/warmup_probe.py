"""A stand-in kernel module for the warm-up tests: never cached, and its ``warm_up()``
notes which process ran it (after ``WARMUP_PROBE_DELAY`` seconds) in the file
``WARMUP_PROBE``."""

import os
import time


class _NeverCached:
    """Not a numba kernel: ``warmup.cached`` reads it as not cached."""


KERNELS = (_NeverCached(),)


def warm_up() -> None:
    time.sleep(float(os.environ.get("WARMUP_PROBE_DELAY", "0")))
    with open(os.environ["WARMUP_PROBE"], "a") as f:
        f.write(f"{os.getpid()}\n")
