"""Range-image plane segmentation (Holz et al. 2011) and its RANSAC swap."""

import numpy as np
import pytest

from cells.office.cells import RangeImagePlanes, RansacPlanes
from cells.segmentation.range_planes import range_image_normals, segment_planes
from cells.types import Intrinsics, PointCloud


def _room_corner(noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """(240, 320, 3) organized cloud: a floor 1 m below the camera, a wall 3 m ahead,
    and a shelf board 0.6 m above the floor in front of the wall (x > 0.3 m only)."""
    k = Intrinsics(320, 240, 290.0, 290.0, 159.5, 119.5)
    rays = k.pixel_rays()
    t = np.full(rays.shape[:2], np.inf, np.float32)
    with np.errstate(divide="ignore"):
        t_floor = np.where(rays[..., 1] > 0, 1.0 / rays[..., 1], np.inf)
        t_board = np.where(rays[..., 1] > 0, 0.4 / rays[..., 1], np.inf)
    t = np.minimum(t, 3.0)  # the wall (rays have z = 1)
    t = np.minimum(t, t_floor)
    board = (rays[..., 0] * t_board > 0.3) & (t_board < 2.5)
    t = np.where(board, t_board, t)
    pts = rays * t[..., None]
    pts[..., 2] += np.random.default_rng(seed).normal(0, noise, t.shape)
    return pts.astype(np.float32)


def test_floor_wall_and_a_parallel_board_are_separate_planes():
    pts = _room_corner(noise=0.003)
    seg = segment_planes(pts, range_image_normals(pts))
    big = [p for p in seg.planes if p.size > 1000]
    normals = np.array([p.normal for p in big])
    offsets = np.array([p.offset for p in big])
    floor = [i for i, n in enumerate(normals) if n[1] < -0.95]
    wall = [i for i, n in enumerate(normals) if n[2] < -0.95]
    assert len(wall) == 1 and abs(offsets[wall[0]] - 3.0) < 0.02
    # the floor (1 m below) and the board (0.4 m below) share a normal, not an offset
    assert sorted(round(float(offsets[i]), 1) for i in floor) == [0.4, 1.0]
    assert seg.labels.shape == pts.shape[:2] and seg.labels.max() == len(seg.planes)


def test_coplanar_patches_apart_in_the_image_are_two_planes():
    pts = _room_corner()
    pts[:, 150:170] = np.nan  # a gap cuts the wall and the floor in two
    seg = segment_planes(pts, range_image_normals(pts))
    walls = [p for p in seg.planes if p.normal[2] < -0.95 and p.size > 500]
    assert len(walls) == 2


def test_ransac_planes_swap_in_with_the_same_output():
    cloud = PointCloud(_room_corner(noise=0.003))
    a = RangeImagePlanes().process(cloud)["planes"]
    b = RansacPlanes(max_planes=4).process(cloud)["planes"]
    assert type(a) is type(b) and a.labels.shape == b.labels.shape
    for planes in (a, b):
        assert any(p.normal[2] < -0.95 and abs(p.offset - 3.0) < 0.03 for p in planes.planes)


def test_unorganized_cloud_gives_no_planes_and_a_warning():
    cell = RangeImagePlanes()
    warned = []
    cell.warn = warned.append
    out = cell.process(PointCloud(np.ones((10, 3), np.float32)))["planes"]
    assert out.planes == [] and warned and "not organized" in warned[0]


@pytest.mark.parametrize("bad", [{"bin_size": 0}, {"merge_angle": 120}, {"min_pixels": 1}])
def test_bad_params_are_refused(bad):
    with pytest.raises(Exception, match=list(bad)[0]):
        RangeImagePlanes(**bad)
