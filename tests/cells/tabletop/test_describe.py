"""Primitive fits and upright recognition on constructed objects."""

import numpy as np
import pytest

from cells.tabletop.describe import describe
from cells.tabletop.recognition import RecognizeUpright, UprightModel

UP = np.array([0.0, 0.0, 1.0])  # plane z = 0 here, so offset 0
RNG = np.random.default_rng(0)


def _cylinder(r=0.04, h=0.1, n=1500):
    a = RNG.uniform(-np.pi / 2, np.pi / 2, n)  # the visible half
    return np.column_stack([r * np.cos(a) + 0.3, r * np.sin(a), RNG.uniform(0, h, n)])


def _box(sx=0.2, sy=0.07, sz=0.28, n=1500):
    faces = RNG.integers(0, 3, n)
    p = RNG.uniform(-0.5, 0.5, (n, 3)) * (sx, sy, sz)
    p[faces == 0, 0] = -sx / 2
    p[faces == 1, 1] = -sy / 2
    p[faces == 2, 2] = sz / 2
    return p + (0, 0, sz / 2)


def _sphere(r=0.045, n=1500):
    v = RNG.normal(size=(n, 3))
    v = v / np.linalg.norm(v, axis=1, keepdims=True) * r
    return v[v[:, 0] < 0] + (0, 0, r)


@pytest.mark.parametrize("make,kind", [(_cylinder, "cylinder"), (_box, "box"),
                                       (_sphere, "sphere")])
def test_best_primitive(make, kind):
    d = describe(make(), 2, UP, 0.0)
    assert d.primitive == kind, d.qualities
    assert d.quality > 0.8


def test_cylinder_dimensions_and_box_extents():
    d = describe(_cylinder(), 2, UP, 0.0)
    assert d.primitive_params["radius"] == pytest.approx(0.04, rel=0.05)
    assert d.box_extents[0] == pytest.approx(0.1, abs=0.005)
    b = describe(_box(), 3, UP, 0.0)
    assert sorted(np.round(b.box_extents, 2)) == [0.07, 0.2, 0.28]


def test_recognition_picks_the_matching_model():
    objects = [describe(_cylinder(), 2, UP, 0.0), describe(_box(), 3, UP, 0.0),
               describe(_sphere(), 4, UP, 0.0)]
    found = RecognizeUpright().process(objects=objects)["detections"]
    assert [d.model for d in found] == ["mug", "cereal_box", "ball"]
    assert all(d.score > 0.5 for d in found)
    np.testing.assert_allclose(found[0].pose[:3, 2], UP, atol=1e-6)  # upright


def test_unknown_below_min_score():
    models = [UprightModel(name="tall", primitive="cylinder", dims=[0.5, 0.2])]
    found = RecognizeUpright(models=models).process(
        objects=[describe(_cylinder(), 2, UP, 0.0)])["detections"]
    assert found[0].model == "unknown"
