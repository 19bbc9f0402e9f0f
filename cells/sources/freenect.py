"""A live Kinect v1 through libfreenect's Python bindings (module ``freenect``).

Raw 11-bit disparity is converted to metres with the standard Kinect v1 fit (Nicolas
Burrus, as used by ROS openni/freenect drivers): z = 1 / (raw · −0.0030711016 +
3.3309495161), raw 2047 meaning no return. When libfreenect provides registered depth
(``DEPTH_REGISTERED``, millimetres aligned to the color camera) it is used instead.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from cells.errors import DeviceError
from cells.sources.base import FrameSource, Sample
from cells.types import Intrinsics, RGBDFrame

RAW_INVALID = 2047


def raw_disparity_to_metres(raw: np.ndarray) -> np.ndarray:
    """(H, W) uint16 raw Kinect v1 disparity (0..2047) → float32 metres, NaN where none."""
    raw = np.asarray(raw)
    with np.errstate(divide="ignore"):
        z = 1.0 / (raw.astype(np.float64) * -0.0030711016 + 3.3309495161)
    valid = (raw < RAW_INVALID) & (z > 0)
    return np.where(valid, z, np.nan).astype(np.float32)


def _import_freenect() -> Any:
    try:
        import freenect
    except ImportError as err:
        raise DeviceError("the freenect backend needs libfreenect's Python bindings "
                          "(module 'freenect'), which are not installed: install "
                          "libfreenect (Debian: apt-get install freenect python3-freenect, "
                          "or build it with -DBUILD_PYTHON3=ON) and connect a Kinect v1; "
                          f"({err})") from err
    return freenect


class FreenectSource(FrameSource):
    """Endless frames from Kinect v1 number ``device``."""

    def __init__(self, device: int = 0):
        self.device = device
        self._fn: Any = None
        self._registered = False

    def open(self) -> None:
        self._fn = _import_freenect()
        self._registered = hasattr(self._fn, "DEPTH_REGISTERED")
        if self._grab_depth() is None:
            raise DeviceError(f"no Kinect v1 answered as device {self.device} (is it "
                              "plugged in, powered, and readable by this user?)")

    def _grab_depth(self) -> tuple[np.ndarray, bool] | None:
        fn = self._fn
        if self._registered:
            got = fn.sync_get_depth(self.device, fn.DEPTH_REGISTERED)
            if got is not None:
                return got[0], True
        got = fn.sync_get_depth(self.device)
        return None if got is None else (got[0], False)

    def count(self) -> None:
        return None

    def read(self, index: int) -> Sample:
        grabbed = self._grab_depth()
        if grabbed is None:
            raise DeviceError(f"Kinect v1 device {self.device} stopped sending frames")
        raw, registered = grabbed
        depth = (np.where(raw > 0, raw.astype(np.float32) / 1000.0, np.nan)
                 if registered else raw_disparity_to_metres(raw)).astype(np.float32)
        rgb = self._fn.sync_get_video(self.device)
        color = None if rgb is None else np.asarray(rgb[0], np.uint8)
        h, w = depth.shape
        if color is not None and color.shape[:2] != (h, w):
            color = None
        frame = RGBDFrame(depth, Intrinsics.kinect_v1(w, h), color, None, time.time(), index)
        return Sample(frame, frame.to_cloud(), None, frame.timestamp)

    def close(self) -> None:
        if self._fn is not None and hasattr(self._fn, "sync_stop"):
            self._fn.sync_stop()
