"""Object boundaries in the organized frame: true contour, occluded, missing data."""

import numpy as np

from cells.occlusion.boundaries import ClassifyBoundaries
from cells.occlusion.codes import CONTOUR, MISSING, OCCLUDED
from cells.occlusion.rules import classify_boundaries, focal_length
from cells.types import Intrinsics, PointCloud

K = Intrinsics(160, 120, 145.0, 145.0, 79.5, 59.5)


def _cloud(z: np.ndarray) -> np.ndarray:
    return (K.pixel_rays() * z[..., None]).astype(np.float32)


def _scene():
    """Background at 2 m; object 2 (far, 1.5 m) in columns 40–99; object 3 (near, 1.0 m)
    in columns 90–129, rows 30–89, in front of it."""
    z = np.full((120, 160), 2.0, np.float32)
    labels = np.ones((120, 160), np.int64)
    z[20:100, 40:100], labels[20:100, 40:100] = 1.5, 2
    z[30:90, 90:130], labels[30:90, 90:130] = 1.0, 3
    return z, labels


def test_a_nearer_object_occludes_and_the_background_is_a_contour():
    z, labels = _scene()
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[40:80, 89] == OCCLUDED).all()  # object 2 goes on behind object 3
    assert (classes[40:80, 40] == CONTOUR).all()  # its left edge: background beyond
    assert (classes[20, 50:80] == CONTOUR).all()
    assert (classes[40:80, 90] == CONTOUR).all()  # the occluder itself ends there
    assert (classes[labels == 1] == 0).all()  # the support has no boundary classes


def test_a_hole_in_the_data_is_missing_and_an_edge_gap_is_not():
    z, labels = _scene()
    z[50:60, 55:65], labels[50:60, 55:65] = np.nan, 0  # dropout inside object 2
    z[20:100, 38:40], labels[20:100, 38:40] = np.nan, 0  # 2 lost pixels at its left edge
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[52:58, 54] == MISSING).all()
    assert (classes[40:80, 40] == CONTOUR).all()


def test_a_shadow_on_the_object_is_missing_and_its_own_shadow_a_contour():
    z, labels = _scene()
    # the near object's projector shadow: a band left of its left edge, on object 2
    z[30:90, 84:90], labels[30:90, 84:90] = np.nan, 0
    # object 2's own shadow on the background, left of it: f·b·(1/1.5 − 1/2) ≈ 1.8 px
    # cast, 3 px missing (wider than lost edge pixels, as wide as a shadow can be here)
    z[20:100, 37:40], labels[20:100, 37:40] = np.nan, 0
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[40:80, 83] == MISSING).all()  # object 2 goes on under the shadow
    assert (classes[40:80, 40] == CONTOUR).all()  # object 2 ends; its shadow is beyond
    right = classify_boundaries(_cloud(z), labels, shadow_side="right").classes
    assert (right[40:80, 83] == OCCLUDED).all()  # on the other side it is no shadow
    z[20:100, 30:37], labels[20:100, 30:37] = np.nan, 0  # 10 px: more than a shadow
    classes = classify_boundaries(_cloud(z), labels).classes
    # what lies beyond the gap is farther: the object ends (a dropout on the background)
    assert (classes[40:80, 40] == CONTOUR).all()
    z[20:100, 34:37], labels[20:100, 34:37] = 1.5, 2  # object 2 again beyond the gap
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[40:80, 40] == MISSING).all()  # a hole in its data


def test_of_two_touching_objects_the_farther_one_is_occluded():
    z = np.full((120, 160), 2.0, np.float32)
    labels = np.ones((120, 160), np.int64)
    z[10:50, 10:40], labels[10:50, 10:40] = 1.004, 2  # 4 mm behind its neighbour
    z[10:50, 40:70], labels[10:50, 40:70] = 1.000, 3
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[15:45, 39] == OCCLUDED).all()
    assert (classes[15:45, 40] == CONTOUR).all()


def test_focal_length_is_read_off_the_cloud():
    z, _ = _scene()
    assert abs(focal_length(_cloud(z)) - 145.0) < 0.5


def test_the_cell_summarizes_per_object_and_warns_on_unorganized_clouds():
    z, labels = _scene()
    cell = ClassifyBoundaries(method="rules")
    out = cell.process(PointCloud(_cloud(z)), labels)
    far = next(s for s in out["summary"] if s["label"] == 2)
    assert far["occluded"] >= 40 and far["contour"] > far["occluded"]
    warned = []
    cell.warn = warned.append
    empty = cell.process(PointCloud(np.ones((5, 3), np.float32)), np.ones(5, np.int64))
    assert empty["summary"] == [] and warned


def test_a_strip_beside_a_near_edge_is_missing_only_in_a_registered_cloud():
    z, labels = _scene()
    z[20:100, 130:150], labels[20:100, 130:150] = 1.5, 2  # object 2 also right of 3
    # the strip right of the near object that the colour camera sees and the depth
    # camera did not: f·b_rgb·(1/1.0 − 1/1.5) ≈ 1.2 px at this focal length; 5 px here
    z[30:90, 130:135], labels[30:90, 130:135] = np.nan, 0
    plain = classify_boundaries(_cloud(z), labels).classes
    assert (plain[40:80, 135] == OCCLUDED).all()  # the near edge's lost pixels
    found = classify_boundaries(_cloud(z), labels, registered=True)
    assert (found.classes[40:80, 135] == MISSING).all()  # object 2 goes on under the strip
    assert (found.classes[40:80, 89] == OCCLUDED).all()  # and behind object 3 as before
    # the pixels decided by the colour camera's strip are marked, and only they
    assert found.colour_strips[40:80, 135].all()
    assert found.colour_strips.sum() == found.colour_strips[30:90, 135].sum()
    assert classify_boundaries(_cloud(z), labels).colour_strips is None


def test_a_wide_gap_on_the_lit_side_is_the_object_turning_away():
    z, labels = _scene()
    z[30:90, 130:135], labels[30:90, 130:135] = np.nan, 0  # right of object 3: no shadow
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[40:80, 129] == MISSING).all()  # grazing dropout on its own surface
    z[30:90, 130:135], labels[30:90, 130:135] = 2.0, 1
    z[30:90, 130:132], labels[30:90, 130:132] = np.nan, 0  # 2 px: its lost edge pixels
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[40:80, 129] == CONTOUR).all()


def test_out_of_range_beyond_the_object_is_a_contour():
    z, labels = _scene()
    z[:20], labels[:20] = np.nan, 0  # nothing returned above object 2, to the image top
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[20, 45:85] == CONTOUR).all()


def test_a_face_slanted_towards_the_camera_is_not_taken_for_an_occluder():
    z = np.full((120, 160), 2.0, np.float32)
    labels = np.ones((120, 160), np.int64)
    cols = np.arange(160, dtype=np.float32)
    slant = 1.2 - 0.003 * (cols - 40)  # 3 mm nearer per pixel to the right
    z[10:50, 10:40], labels[10:50, 10:40] = slant[10:40], 2
    # object 3 continues the slant 4 mm behind object 2's edge: object 2 is in front
    z[10:50, 40:70], labels[10:50, 40:70] = slant[40:70] + 0.004, 3
    classes = classify_boundaries(_cloud(z), labels).classes
    assert (classes[15:45, 39] == CONTOUR).all()
    assert (classes[15:45, 40] == OCCLUDED).all()
