"""Moving least squares: noise removed, curvature kept by the quadric, upsampling on the
surface."""

import numpy as np
import pytest

from cells.filters.mls import MovingLeastSquares, mls
from cells.types import PointCloud


def _cap(radius: float, noise: float, n: int = 8000) -> np.ndarray:
    """Points (M, 3) of the upper half of a sphere of ``radius`` at the origin, with
    Gaussian noise of ``noise`` metres (seeded); the default density is a Kinect's at
    about 0.6 m (3 mm apart)."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d[:, 2] > 0]
    return radius * d + rng.normal(scale=noise, size=d.shape)


def _rms_off(points: np.ndarray, radius: float) -> float:
    return float(np.sqrt(np.mean((np.linalg.norm(points, axis=1) - radius) ** 2)))


def test_smoothing_removes_most_of_the_noise_and_gives_the_normals():
    pts = _cap(0.05, 0.001)
    out, normals = mls(pts, 0.01, order=2)
    assert len(out) == len(pts)
    assert _rms_off(out, 0.05) < 0.45 * _rms_off(pts, 0.05)
    radial = out / np.linalg.norm(out, axis=1, keepdims=True)
    assert np.median(np.abs((normals * radial).sum(axis=1))) > np.cos(np.radians(6))


def test_the_quadric_keeps_a_tight_curve_the_plane_flattens():
    pts = _cap(0.02, 0.0003)
    plane, _ = mls(pts, 0.01, order=1)
    quadric, _ = mls(pts, 0.01, order=2)
    plane_bias = np.mean(np.linalg.norm(plane, axis=1) - 0.02)
    quadric_bias = np.mean(np.linalg.norm(quadric, axis=1) - 0.02)
    assert plane_bias < -5e-5  # a plane cuts the chord: pulled inwards
    assert abs(quadric_bias) < 0.2 * abs(plane_bias)
    assert _rms_off(quadric, 0.02) < _rms_off(plane, 0.02)


@pytest.mark.parametrize("method", ["sample_local_plane", "voxel_grid_dilation"])
def test_upsampling_adds_points_on_the_surface(method):
    pts = _cap(0.05, 0.001)
    out, normals = mls(pts, 0.01, 2, method)
    assert len(out) > 1.5 * len(pts) and np.isfinite(normals).all()
    assert _rms_off(out, 0.05) < 0.6 * _rms_off(pts, 0.05)


def test_the_cell_skips_nan_and_warns_on_too_few_points():
    grid = np.full((20, 30, 3), np.nan, np.float32)
    grid[5:15, 5:25] = _cap(0.05, 0.001)[:200].reshape(10, 20, 3)
    out = MovingLeastSquares(radius=0.015).process(PointCloud(grid))["cloud"]
    assert out.points.shape == (200, 3) and out.normals is not None
    cell = MovingLeastSquares()
    warned = []
    cell.warn = warned.append
    empty = cell.process(PointCloud(np.full((4, 3), np.nan, np.float32)))["cloud"]
    assert len(empty) == 0 and warned
    with pytest.raises(Exception, match="order"):
        MovingLeastSquares(order=3)
