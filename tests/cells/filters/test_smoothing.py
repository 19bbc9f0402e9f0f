"""Edge-preserving depth smoothing."""

import numpy as np

from cells.filters.smoothing import DepthSmoothing
from cells.types import Intrinsics, PointCloud


def _step(noise: float) -> np.ndarray:
    """A wall at 2 m with a box face at 1.5 m on the left half, noisy depth."""
    k = Intrinsics(160, 120, 145.0, 145.0, 79.5, 59.5)
    z = np.where(np.arange(160)[None, :] < 80, 1.5, 2.0) * np.ones((120, 1))
    z = z + np.random.default_rng(0).normal(0, noise, z.shape)
    return (k.pixel_rays() * z[..., None]).astype(np.float32)


def test_noise_goes_down_and_the_depth_step_stays_sharp():
    pts = _step(0.01)
    out = DepthSmoothing(radius=2).process(PointCloud(pts))["cloud"].points
    z0, z1 = pts[..., 2], out[..., 2]
    assert z1[:, 90:150].std() < 0.4 * z0[:, 90:150].std()
    assert np.abs(z1[:, 78] - 1.5).max() < 0.05 and np.abs(z1[:, 81] - 2.0).max() < 0.05
    rays0 = pts / pts[..., 2:]
    rays1 = out / out[..., 2:]
    assert np.allclose(rays0, rays1, atol=1e-5)  # points move along their rays only


def test_missing_pixels_stay_missing_and_unorganized_clouds_pass():
    pts = _step(0.0)
    pts[10:20, 10:20] = np.nan
    out = DepthSmoothing().process(PointCloud(pts))["cloud"].points
    assert np.isnan(out[10:20, 10:20]).all() and np.isfinite(out[30:, 30:]).all()
    cell = DepthSmoothing()
    warned = []
    cell.warn = warned.append
    flat = PointCloud(np.ones((5, 3), np.float32))
    assert cell.process(flat)["cloud"] is flat and warned
