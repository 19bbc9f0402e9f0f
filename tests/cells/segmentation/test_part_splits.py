"""Cutting a part that holds two objects before the merging: two level tops (a box on a
box), two flat colours side by side (two plain objects flush in a row)."""

import numpy as np

from cells.geometry.plane import Plane
from cells.segmentation.merge import MergeParts
from cells.segmentation.part_splits import split_colours, split_levels
from cells.types import PointCloud


def _box_points(x0, x1, y0, y1, z0, z1, n=12):
    """The top (normal up) and front face (normal −y) of a box, (N, 3) points and
    normals."""
    x, y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    top = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z1)])
    x, z = np.meshgrid(np.linspace(x0, x1, n), np.linspace(z0, z1, n))
    front = np.column_stack([x.ravel(), np.full(x.size, y0), z.ravel()])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (len(top), 1)),
                         np.tile([0.0, -1.0, 0.0], (len(front), 1))])
    return np.vstack([top, front]), normals


def test_a_part_holding_a_box_on_a_box_is_split_at_their_two_tops():
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros((1, 1), bool), np.zeros((0, 3)))

    def part_of(boxes, noise=0.0, stray=0):
        got = [_box_points(*b) for b in boxes]
        if len(boxes) == 2:  # what the upper box stands on is hidden
            (pts, nrm), (x0, x1, y0, y1, z0, _) = got[0], boxes[1]
            hidden = ((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0)
                      & (pts[:, 1] < y1) & (pts[:, 2] >= z0))
            got[0] = (pts[~hidden], nrm[~hidden])
        pts = np.vstack([g[0] for g in got])
        pts[:, 2] += np.random.default_rng(3).normal(0, noise, len(pts))
        nrm = np.vstack([g[1] for g in got])
        if stray:  # level pixels far below both tops (a spot of the table's fringe)
            pts = np.vstack([pts, np.tile([0.09, 0.09, 0.005], (stray, 1))])
            nrm = np.vstack([nrm, np.tile([0.0, 0.0, 1.0], (stray, 1))])
        pts, nrm = pts[None].astype(np.float32), nrm[None].astype(np.float32)
        sizes = [len(g[0]) for g in got]
        labels = np.full((1, sum(sizes)), 2, np.uint32)  # one part: no valley was seen
        part_of.cloud, part_of.labels = PointCloud(pts, None, nrm), labels
        return split_levels(labels, part_of.cloud, plane, 0.015, 30), sizes

    # a box 5 cm high with one 4 cm high on it, set back 2 cm
    out, (lower, upper) = part_of([(-0.1, 0.1, -0.1, 0.1, 0.0, 0.05),
                                   (-0.05, 0.05, -0.08, 0.02, 0.05, 0.09)])
    assert len(set(out[0, :lower])) == 1 and len(set(out[0, lower:])) == 1
    assert out[0, 0] != out[0, -1]
    # MergeParts splits the scene's only part as well, and keeps the two boxes apart
    objects = MergeParts(level_split=0.015).process(part_of.cloud, part_of.labels,
                                                    plane)["labels"]
    assert {*objects[0, :lower]} | {*objects[0, lower:]} == {2, 3}
    assert len({*objects[0, :lower]}) == 1 and objects[0, 0] != objects[0, -1]
    # a tall box beside a short one: the tall one keeps its foot below the short's top
    out, (tall, short) = part_of([(0.0, 0.06, 0.0, 0.06, 0.0, 0.15),
                                  (0.07, 0.15, 0.0, 0.06, 0.0, 0.06)])
    assert len(set(out[0, :tall])) == 1 and out[0, 0] != out[0, -1]
    # the tops 2.5 cm apart under 3 mm of noise (no clean 1.5 cm gap in the heights), and
    # three stray level pixels below both: still split at the two tops
    out, (lower, upper) = part_of([(-0.1, 0.1, -0.1, 0.1, 0.0, 0.05),
                                   (-0.05, 0.05, -0.08, 0.02, 0.05, 0.075)],
                                  noise=0.003, stray=3)
    top = np.flatnonzero(_box_points(-0.05, 0.05, -0.08, 0.02, 0.05, 0.075)[1][:, 2] > 0)
    assert np.mean(out[0, lower + top] != out[0, 0]) > 0.9
    # one box: one part, noisy or not
    for noise in (0.0, 0.003):
        out, _ = part_of([(-0.1, 0.1, -0.1, 0.1, 0.0, 0.05)], noise=noise)
        assert set(out[0]) == {2}


def _two_halves(left, right, noise, seed=0):
    """Colours (40, 60, 3) uint8 of one part: ``left`` in columns 0..29, ``right`` in
    30..59 (RGB 0..255, or a callable giving a (40, 30, 3) block), shaded from 0.6 to 1
    down the rows (one face lit less than another) with Gaussian noise of ``noise``
    levels."""
    rng = np.random.default_rng(seed)
    img = np.zeros((40, 60, 3))
    for cols, colour in ((slice(0, 30), left), (slice(30, 60), right)):
        img[:, cols] = colour(rng) if callable(colour) else colour
    img *= np.linspace(0.6, 1.0, 40)[:, None, None]
    return np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)


def _print(rng):
    """A printed block (40, 30, 3): two inks blended in every pixel in any proportion."""
    share = rng.random((40, 30, 1))
    return share * np.array([60.0, 60.0, 160.0]) + (1 - share) * np.array([200.0, 180.0, 60.0])


def test_two_flat_colours_side_by_side_are_split_at_their_boundary():
    labels = np.full((40, 60), 2, np.uint32)
    colours = _two_halves((200, 40, 40), (40, 90, 200), noise=3.0)
    out = split_colours(labels, colours, 60, 0.2)
    assert len(set(out[:, :28].ravel())) == 1 and len(set(out[:, 32:].ravel())) == 1
    assert out[0, 0] != out[0, -1]


def test_one_colour_a_print_or_colours_too_alike_stay_one_part():
    labels = np.full((40, 60), 2, np.uint32)
    for left, right in (((200, 40, 40), (200, 40, 40)),  # one colour, shaded
                        (_print, _print),  # a printed face: inks blend
                        ((200, 40, 40), _print),  # a plain red side beside a print
                        ((200, 40, 40), (190, 50, 45))):  # too alike to be two
        out = split_colours(labels, _two_halves(left, right, noise=3.0), 60, 0.2)
        assert set(out.ravel()) == {2}
    # two flat colours, but the second scattered in specks (letters on a ground)
    colours = _two_halves((200, 40, 40), (200, 40, 40), noise=1.0)
    specks = np.random.default_rng(1).random((40, 60)) < 0.3
    colours[specks] = (40, 90, 200)
    assert set(split_colours(labels, colours, 60, 0.2).ravel()) == {2}
