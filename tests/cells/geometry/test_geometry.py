"""The geometry room: image morphology, circle fits and plane fits on known shapes."""

import numpy as np

from cells.geometry.fits import fit_circle
from cells.geometry.image import dilate, shift
from cells.geometry.plane import inside_hull, plane_hull, ransac_plane


def test_dilate_grows_a_cross_one_step_per_radius():
    mask = np.zeros((7, 7), bool)
    mask[3, 3] = True
    grown = dilate(mask, 2)
    ys, xs = np.nonzero(grown)
    assert (np.abs(ys - 3) + np.abs(xs - 3)).max() == 2 and grown.sum() == 13
    assert not mask[2, 3]  # the input is left as it was


def test_shift_reads_the_neighbour_and_fills_outside():
    a = np.arange(12).reshape(3, 4)
    b = shift(a, 0, 1, -1)  # b[y, x] = a[y, x + 1]
    assert b[0].tolist() == [1, 2, 3, -1]
    assert shift(a, -1, 0, -1)[:, 0].tolist() == [-1, 0, 4]


def test_fit_circle_recovers_centre_and_radius():
    t = np.random.default_rng(0).uniform(0, 2 * np.pi, 50)
    uv = np.column_stack([0.3 + 0.05 * np.cos(t), -0.1 + 0.05 * np.sin(t)])
    centre, radius = fit_circle(uv)
    assert np.allclose(centre, [0.3, -0.1]) and np.isclose(radius, 0.05)


def test_ransac_keeps_the_plane_near_up_and_its_hull_contains_it():
    rng = np.random.default_rng(1)
    table = np.column_stack([rng.uniform(-0.5, 0.5, (2000, 2)), np.full(2000, 0.7)])
    wall = np.column_stack([rng.uniform(-0.5, 0.5, 3000), np.full(3000, 0.6),
                            rng.uniform(0, 1.5, 3000)])  # larger, but vertical
    up = np.array([0.0, 0.0, -1.0])  # a camera at the origin looking down at the table
    found = ransac_plane(np.vstack([table, wall]), up, 5.0, 0.01, 200,
                         np.random.default_rng(0))
    normal, offset = found
    assert np.allclose(normal, up, atol=1e-3) and np.isclose(offset, 0.7, atol=1e-3)
    hull = plane_hull(table, normal, offset)
    assert inside_hull(np.array([[0.0, 0.0, 0.5], [0.9, 0.0, 0.5]]), normal, hull).tolist() \
        == [True, False]


def test_ransac_with_a_height_range_takes_the_table_not_the_larger_floor():
    rng = np.random.default_rng(2)
    table = np.column_stack([rng.uniform(-0.4, 0.4, (1500, 2)), np.full(1500, 1.3)])
    floor = np.column_stack([rng.uniform(-2, 2, (8000, 2)), np.full(8000, 2.1)])
    points = np.vstack([table, floor])
    up = np.array([0.0, 0.0, -1.0])
    # the floor's normals tilted by noise: planes through its points that cut the range
    normals = np.tile(up, (len(points), 1)) + rng.normal(0, 0.03, (len(points), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normal, offset = ransac_plane(points, up, 5.0, 0.01, 100, np.random.default_rng(0),
                                  offset_range=(0.5, 2.05), point_normals=normals)
    assert np.isclose(offset, 1.3, atol=0.01)  # the floor (2.1 m below) is out of range
