"""Import Open3D on demand, loading the ``libusb-1.0`` it links against from the
``libusb-package`` wheel first, so a pip-only install works without the system library.

Use ``from cells.o3d import open3d`` inside functions, never at module import time, so
that ``graphkit`` and light cells start fast.
"""

from __future__ import annotations

import ctypes
from functools import cache
from types import ModuleType


@cache
def _load() -> ModuleType:
    try:
        import libusb_package
        path = libusb_package.get_library_path()
        if path is not None:
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except (ImportError, OSError):  # fall back to a system libusb, if any
        pass
    try:
        import open3d
    except ImportError as err:
        raise ImportError(f"Open3D could not be imported ({err}); install the project with "
                          "'pip install -e .' (it brings open3d and libusb-package)") from err
    return open3d


def __getattr__(name: str) -> ModuleType:
    if name == "open3d":
        return _load()
    raise AttributeError(name)
