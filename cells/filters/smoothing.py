"""Edge-preserving depth smoothing of an organized cloud.

Each pixel's depth becomes the mean depth of the pixels in a (2r+1)² window whose depth
is within ``range_tolerance``·z of its own (a bilateral filter with a box spatial kernel
and a step range kernel, as PCL's FastBilateralFilter approximates Paris & Durand 2006).
The point moves along its own viewing ray, so the image structure is kept. It averages
out axial noise and the Kinect's disparity quantization bands, and leaves depth jumps
alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params


def smooth_depth(points: np.ndarray, radius: int, range_tolerance: float) -> np.ndarray:
    """(H, W, 3) float32 points moved along their rays to the windowed mean depth."""
    z = points[..., 2].astype(np.float32)
    h, w = z.shape
    valid = np.isfinite(z)
    zz = np.where(valid, z, np.float32(np.inf))
    pad = np.pad(zz, radius, constant_values=np.inf)
    total = np.zeros_like(z)
    count = np.zeros_like(z)
    tol = np.float32(range_tolerance) * np.where(valid, z, 0)
    diff = np.empty_like(z)
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            nb = pad[dy:dy + h, dx:dx + w]
            with np.errstate(invalid="ignore"):
                np.subtract(nb, zz, out=diff)
                near = np.abs(diff, out=diff) <= tol
            np.add(total, nb, out=total, where=near)
            count += near
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(valid, (total / count) / z, np.nan)
    return (points * scale[..., None]).astype(np.float32)


class DepthSmoothing(Cell):
    """Edge-preserving smoothing of an organized cloud's depth (see module doc)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),)
    outputs = (Output("cloud", PointCloud, "the same pixels moved along their rays"),)

    class Params(Params):
        radius: int = Field(2, ge=1, le=7, description="Window half-width, pixels.")
        range_tolerance: float = Field(0.03, gt=0, description="Neighbours whose depth "
                                       "differs by more than this share of the depth "
                                       "are left out.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        if not cloud.organized:
            self.warn("the cloud is not organized: passed on unsmoothed")
            return {"cloud": cloud}
        pts = smooth_depth(cloud.points, self.params.radius, self.params.range_tolerance)
        return {"cloud": PointCloud(pts, cloud.colors, None, cloud.labels)}
