"""An unorganized cloud runs through the organized cells: a camera's back-projection is
scattered back into its own image (every point on its pixel), labels come back one per
input point in input order, and clouds no camera fits get a warning, not a crash."""

import numpy as np
import pytest

from cells.filters.organize import OrganizeCloud, RestoreLayout, fit_lattice, organize
from cells.io.pcd import read_pcd
from cells.types import Intrinsics, PointCloud


def _shuffled(cloud: PointCloud, seed: int = 0) -> tuple[PointCloud, np.ndarray]:
    """The finite points of an organized cloud, shuffled; and each one's flat pixel."""
    flat = cloud.flat()
    order = np.random.default_rng(seed).permutation(np.flatnonzero(flat.valid_mask()))
    return PointCloud(flat.points[order], flat.colors[order]), order


def test_a_real_kinect_frame_shuffled_comes_back_to_its_own_pixels(data_dir):
    cloud = read_pcd(data_dir / "mosd" / "learn0.pcd")
    shuffled, pixel = _shuffled(cloud)
    organized, layout = organize(shuffled)
    assert layout.fitted and layout.exact and layout.shape == cloud.shape
    assert np.array_equal(layout.pixel, pixel)  # each point on the pixel it came from
    k = Intrinsics.from_cloud(cloud.points)
    assert layout.intrinsics.fx == pytest.approx(k.fx, abs=0.01)
    assert layout.intrinsics.cx == pytest.approx(k.cx, abs=0.01)
    same = cloud.valid_mask()
    assert np.array_equal(organized.valid_mask(), same)
    assert np.array_equal(organized.points[same], cloud.points[same])
    assert np.array_equal(organized.colors[same], cloud.colors[same])


def test_labels_come_back_per_input_point_in_input_order(data_dir):
    cloud = read_pcd(data_dir / "mosd" / "learn6.pcd")
    shuffled, pixel = _shuffled(cloud, seed=3)
    out = OrganizeCloud().process(cloud=shuffled, frame=None)
    assert out["frame"].depth.shape == cloud.shape  # a depth frame of the fitted camera
    image_labels = np.arange(np.prod(cloud.shape), dtype=np.uint32).reshape(cloud.shape)
    back = RestoreLayout().process(labels=image_labels, cloud=out["cloud"],
                                   original=shuffled, layout=out["layout"])
    assert back["cloud"] is shuffled
    assert np.array_equal(back["labels"], pixel)


def test_an_organized_cloud_passes_through(data_dir):
    cloud = read_pcd(data_dir / "mosd" / "learn0.pcd")
    out = OrganizeCloud().process(cloud=cloud, frame=None)
    assert out["cloud"] is cloud and out["layout"] is None
    labels = np.ones(cloud.shape, np.uint32)
    assert RestoreLayout().process(labels=labels, cloud=cloud, original=cloud,
                                   layout=None)["labels"] is labels


def test_the_lattice_of_a_synthetic_camera_with_missing_columns():
    f, c = 571.3, 300.25
    u = np.array([0, 1, 2, 5, 6, 9, 40, 41, 42] * 20)  # columns missing between
    t = (u - c) / f
    spacing, _, index = fit_lattice(t.astype(np.float32).astype(np.float64))
    assert spacing == pytest.approx(1 / f, rel=1e-5)
    assert np.array_equal(index, u)
    assert fit_lattice(np.random.default_rng(0).uniform(-0.5, 0.5, 500)) is None


def test_a_cloud_no_camera_fits_is_projected_into_a_virtual_one_with_a_warning():
    rng = np.random.default_rng(1)
    merged = PointCloud(rng.uniform([-0.3, -0.2, 0.8], [0.3, 0.2, 1.2], (2000, 3)))
    with pytest.warns(UserWarning, match="no single camera's image"):
        out = OrganizeCloud().process(cloud=merged, frame=None)
    assert out["layout"] is not None and not out["layout"].fitted
    assert (out["layout"].pixel >= 0).mean() > 0.5


@pytest.mark.parametrize("points", [np.full((10, 3), np.nan), np.zeros((1, 3)),
                                    np.array([[0.1, 0.2, -1.0], [0.0, 0.1, -2.0]])],
                         ids=["no finite point", "one point", "behind the camera"])
def test_clouds_no_camera_fits_give_a_warning_and_empty_labels(points):
    cloud = PointCloud(points)
    with pytest.warns(UserWarning, match="no camera fits it; empty labels"):
        out = OrganizeCloud().process(cloud=cloud, frame=None)
    back = RestoreLayout().process(labels=np.zeros(out["layout"].shape, np.uint32),
                                   cloud=out["cloud"], original=cloud,
                                   layout=out["layout"])
    assert back["labels"].shape == (len(points),) and not back["labels"].any()


def test_a_quantized_cloud_whose_lattice_would_make_a_huge_image_gets_the_virtual_camera():
    # x/z and y/z on a lattice 2e-5 apart over a span of 1: 50,000 pixels a side
    k = np.array([0, 1, 2, 3, 50_000]) * 2e-5
    u, v = np.meshgrid(k, k)
    t = np.stack([u.ravel() - 0.5, v.ravel() - 0.5, np.ones(u.size)], -1)
    with pytest.warns(UserWarning, match="virtual Kinect camera"):
        out = OrganizeCloud().process(cloud=PointCloud(t), frame=None)
    assert out["cloud"].shape == (480, 640)
