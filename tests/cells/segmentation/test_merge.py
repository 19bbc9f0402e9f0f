"""Merging parts into objects by colour: parts of one object share its colour — a cylinder
standing on a box, two pieces of an object split by what stands in front of it."""

import numpy as np

from cells.geometry.plane import Plane
from cells.segmentation.merge import MergeParts
from cells.types import PointCloud

RED, BLUE = (200, 40, 40), (40, 40, 200)


def _scene(parts):
    """An organized 60 × 80 grid, 2 mm a pixel, on a table at y = 0.3 (camera y down);
    ``parts``: (label, rows, cols, depth m, colour). Returns cloud, part labels, plane."""
    rows, cols = np.mgrid[0:60, 0:80]
    points = np.stack([-0.08 + cols * 0.002, 0.18 + rows * 0.002,
                       np.full(rows.shape, 1.2)], axis=-1).astype(np.float32)
    colours = np.full((60, 80, 3), 120, np.uint8)
    labels = np.zeros((60, 80), np.uint32)
    for label, r, c, depth, colour in parts:
        labels[r, c] = label
        points[r, c, 2] = depth
        colours[r, c] = colour
    plane = Plane(np.array([0.0, -1.0, 0.0], np.float32), 0.3, np.zeros((60, 80), bool),
                  np.array([[-1.0, 0.3, 0.5], [1.0, 0.3, 0.5], [1.0, 0.3, 2.0],
                            [-1.0, 0.3, 2.0]]))
    return PointCloud(points, colours), labels, plane


def _objects(parts, **params):
    cloud, labels, plane = _scene(parts)
    out = MergeParts(**params).process(cloud, labels, plane)["labels"]
    return [len(np.unique(out[labels == k])) == 1 and int(out[labels == k][0])
            for k, *_ in parts]


def test_a_cylinder_on_a_box_of_its_colour_is_one_object_a_box_on_a_box_is_two():
    box = (2, slice(35, 60), slice(10, 70), 1.0)
    top = (3, slice(10, 35), slice(30, 50), 1.0)  # above the box's height range
    one = _objects([(*box, RED), (*top, RED)], same_colour=0.04)
    assert one[0] and one[0] == one[1]
    two = _objects([(*box, RED), (*top, BLUE)], same_colour=0.04)
    assert two[0] != two[1]
    assert len(set(_objects([(*box, RED), (*top, RED)]))) == 2  # off by default


def test_parts_of_one_colour_a_cut_rim_apart_join_farther_ones_do_not():
    inner = (2, slice(35, 60), slice(10, 40), 1.0)
    for gap, joined in ((0.015, True), (0.04, False)):
        outer = (3, slice(35, 60), slice(40, 70), 1.0 + gap)  # its rim's pixels lost
        got = _objects([(*inner, RED), (*outer, RED)], same_colour=0.04)
        assert (got[0] == got[1]) is joined


def test_an_object_split_by_one_in_front_of_it_is_joined_across_it():
    left = (2, slice(35, 60), slice(0, 25), 1.0)
    right = (3, slice(35, 60), slice(55, 80), 1.0)
    front = (4, slice(30, 60), slice(25, 55), 0.9)  # 10 cm nearer, another colour
    got = _objects([(*left, RED), (*right, RED), (*front, BLUE)], same_colour=0.04)
    assert got[0] == got[1] != got[2]
    apart = _objects([(*left, RED), (*right, (40, 200, 40)), (*front, BLUE)],
                     same_colour=0.04)
    assert len(set(apart)) == 3


def test_a_mugs_inside_is_within_its_circle_a_box_against_it_is_not():
    from cells.segmentation.merge import _inside_footprint
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros((1, 1), bool), np.zeros((0, 3)))
    ang, z = np.meshgrid(np.linspace(-2.4, -0.7, 30), np.linspace(0, 0.1, 10))
    front = np.column_stack([0.04 * np.cos(ang.ravel()), 0.04 * np.sin(ang.ravel()),
                             z.ravel()])  # the seen front of a can, radius 4 cm
    inside = front * [-0.85, -0.85, 1]  # its inner back wall, across the axis
    # the side of a box touching the can, seen nearly edge-on: all its feet within the
    # can's radius plus the tolerance, but centred outside the can
    x, z2 = np.meshgrid(np.linspace(0.039, 0.048, 20), np.linspace(0, 0.08, 10))
    box = np.column_stack([x.ravel(), np.full(x.size, -0.01), z2.ravel()])
    assert _inside_footprint(front, inside, plane, 0.01) > 0.9
    assert _inside_footprint(front, box, plane, 0.01) == 0.0


def test_a_bowls_inner_wall_is_within_the_circle_of_its_rim():
    from cells.segmentation.merge import _inside_footprint
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros((1, 1), bool), np.zeros((0, 3)))
    ang, z = np.meshgrid(np.linspace(-2.4, -0.7, 30), np.linspace(0, 0.06, 12))
    radius = 0.045 + 0.05 * z / 0.06  # a bowl's flank: 4.5 cm at its foot, 9.5 at its rim
    front = np.column_stack([(radius * np.cos(ang)).ravel(), (radius * np.sin(ang)).ravel(),
                             z.ravel()])  # no one circle fits all of it
    inside = front * [-0.9, -0.9, 1]  # the inner back wall, across the axis
    assert _inside_footprint(front, inside, plane, 0.01) > 0.9
    beside = front + [0.2, 0.0, 0.0]  # another bowl, next to it
    assert _inside_footprint(front, beside, plane, 0.01) < 0.1


def test_a_short_arc_is_no_circle_its_neighbour_behind_it_is_not_inside():
    from cells.segmentation.merge import _inside_footprint
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros((1, 1), bool), np.zeros((0, 3)))
    # a nearly flat face 8 cm wide whose feet fit a 20 cm circle (a 23° arc): no round
    # object shows so little of itself, so its footprint is its hull, not that circle
    ang, z = np.meshgrid(np.linspace(-np.pi / 2 - 0.2, -np.pi / 2 + 0.2, 30),
                         np.linspace(0, 0.1, 10))
    face = np.column_stack([0.2 * np.cos(ang.ravel()), 0.2 + 0.2 * np.sin(ang.ravel()),
                            z.ravel()])
    ang2, z2 = np.meshgrid(np.linspace(-2.4, -0.7, 30), np.linspace(0, 0.08, 10))
    behind = np.column_stack([0.03 * np.cos(ang2.ravel()), 0.1 + 0.03 * np.sin(ang2.ravel()),
                              z2.ravel()])  # a can 10 cm behind the face's middle
    assert _inside_footprint(face, behind, plane, 0.01) == 0.0


def test_a_bowls_footprint_is_its_rim_when_its_flank_also_fits_its_foot():
    from cells.segmentation.merge import _inside_footprint
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros((1, 1), bool), np.zeros((0, 3)))
    # a squat bowl seen from in front: its flank widens from 4.5 to 5.5 cm, which one
    # circle fits, then flares to its 7.5 cm rim (the top fifth)
    ang, t = np.meshgrid(np.linspace(-3.0, -0.14, 40), np.linspace(0, 1, 20))
    radius = np.where(t < 0.8, 0.045 + 0.01 * t / 0.8, 0.055 + 0.02 * (t - 0.8) / 0.2)
    front = np.column_stack([(radius * np.cos(ang)).ravel(), (radius * np.sin(ang)).ravel(),
                             (0.06 * t).ravel()])
    ang2, z2 = np.meshgrid(np.linspace(0.7, 2.4, 20), np.linspace(0.01, 0.06, 8))
    inner = np.column_stack([0.065 * np.cos(ang2.ravel()), 0.065 * np.sin(ang2.ravel()),
                             z2.ravel()])  # its inner back wall, inside the rim
    assert _inside_footprint(front, inner, plane, 0.01) > 0.9


def test_a_bowls_floor_seen_as_the_plane_joins_the_bowl_the_table_seen_between_stays():
    # a 50 × 80 image, 5 mm a pixel, of a table 0.3 m below a camera looking along -y
    rows, cols = np.mgrid[0:50, 0:80]
    x, z = cols * 0.005, 0.8 + rows * 0.005
    height = np.zeros(rows.shape)
    labels = np.ones(rows.shape, np.uint32)
    r = np.hypot(rows - 25, cols - 25)
    wall = (r >= 10) & (r < 15)  # the bowl's flank, rising 5 cm to its rim
    height[wall] = 0.006 + (r[wall] - 10) / 5 * 0.05
    labels[wall] = 2
    height[r < 10] = 0.005  # its floor, as near the table as the plane's inliers
    hole = np.hypot(rows - 25, cols - 62) < 6  # the table seen in a gap between objects
    labels[hole & (np.hypot(rows - 25, cols - 62) >= 4)] = 0
    labels[(rows >= 15) & (rows < 35) & (cols >= 50) & (cols < 75) & ~hole] = 3
    height[labels == 3] = 0.08
    points = np.stack([x, 0.3 - height, z], axis=-1).astype(np.float32)
    plane = Plane(np.array([0.0, -1.0, 0.0], np.float32), 0.3, labels == 1,
                  np.array([[-1.0, 0.3, 0.5], [1.0, 0.3, 0.5], [1.0, 0.3, 2.0],
                            [-1.0, 0.3, 2.0]]))
    cloud = PointCloud(points, None)
    out = MergeParts(floor_least=5).process(cloud, labels, plane)["labels"]
    bowl = int(out[25, 12])
    assert bowl >= 2 and set(np.unique(out[r < 10])) == {bowl}
    assert set(np.unique(out[np.hypot(rows - 25, cols - 62) < 4])) == {1}
    assert set(np.unique(out[labels == 3])) - {bowl, 1}  # the box stays its own
    assert (out[(labels == 1) & (r >= 15) & ~hole] == 1).all()
    off = MergeParts().process(cloud, labels, plane)["labels"]  # floor_least 0: off
    assert (off[r < 10] == 1).all()


def test_islands_of_the_table_that_join_only_each_other_stay_the_plane():
    # the table seen through a ring-shaped gap and through a hole inside it (a disc
    # within the ring's footprint), cut off from the rest of the table by unlabelled
    # pixels; two boxes stand elsewhere
    rows, cols = np.mgrid[0:50, 0:80]
    r = np.hypot(rows - 25, cols - 25)
    labels = np.ones(rows.shape, np.uint32)
    labels[(r >= 14) & (r < 16)] = 0  # cuts the ring from the table
    labels[(r >= 6) & (r < 8)] = 0  # and the disc from the ring
    labels[(rows >= 15) & (rows < 35) & (cols >= 55) & (cols < 65)] = 2
    labels[(rows >= 15) & (rows < 35) & (cols >= 68) & (cols < 78)] = 3
    height = np.where(labels >= 2, 0.08, 0.0)
    points = np.stack([cols * 0.005, 0.3 - height, 0.8 + rows * 0.005],
                      axis=-1).astype(np.float32)
    plane = Plane(np.array([0.0, -1.0, 0.0], np.float32), 0.3, labels == 1,
                  np.array([[-1.0, 0.3, 0.5], [1.0, 0.3, 0.5], [1.0, 0.3, 2.0],
                            [-1.0, 0.3, 2.0]]))
    out = MergeParts(floor_least=5).process(PointCloud(points, None), labels, plane)
    out = out["labels"]
    assert (out[labels == 1] == 1).all()
    assert {*out[labels == 2]} | {*out[labels == 3]} == {2, 3}
