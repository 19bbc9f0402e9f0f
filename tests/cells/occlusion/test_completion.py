"""Completing hidden surface with an upright primitive, carved by what the sensor saw."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cells.features.normals import OrganizedNormals
from cells.occlusion.baselines import ConvexHullCompletion, NoCompletion, hull_samples
from cells.occlusion.completion import (
    CompleteObjects,
    _as_dict,
    complete_object,
    completing_edges,
    hidden_region,
    hidden_samples,
    pinhole,
)
from cells.occlusion.priors import box_surface, cylinder_surface
from cells.occlusion.rules import classify_boundaries
from cells.segmentation.cells import SupportPlane
from cells.sim import families
from cells.sim.render import render_scene
from cells.sim.scene import Camera, Scene, box_part, cylinder_part, look_at, translation


def _table_scene() -> Scene:
    """A box and a cylinder on a table, a tall box in front hiding half of the cylinder."""
    top, _legs = families._table_parts(1.2, 0.8, 0.75, pedestal=False)
    objs = [families._obj("table", [top], np.eye(4), [0.6, 0.4, 0.3], "support"),
            families._obj("box", [box_part(0.12, 0.08, 0.10, (0, 0, 0.05))],
                          translation(-0.15, 0.0, 0.75), [0.2, 0.5, 0.8]),
            families._obj("can", [cylinder_part(0.04, 0.14, (0, 0, 0.07))],
                          translation(0.12, 0.05, 0.75), [0.8, 0.2, 0.2]),
            families._obj("front", [box_part(0.06, 0.04, 0.2, (0, 0, 0.1))],
                          translation(0.145, -0.10, 0.75), [0.3, 0.8, 0.3])]
    cam = Camera(pose=look_at((0.0, -0.9, 1.3), (0.0, 0.0, 0.8)).tolist())
    return Scene(camera=cam, objects=objs)


@pytest.fixture(scope="module")
def rendered():
    frame, truth = render_scene(_table_scene(), seed=0)
    cloud = frame.to_cloud()
    plane = SupportPlane().process(OrganizedNormals().process(cloud)["cloud"], frame)["plane"]
    return frame, truth, cloud, plane


def _true_surface(obj):
    m = obj.mesh.transformed(obj.pose)
    return np.asarray(m.to_open3d().sample_points_uniformly(20000).points)


@pytest.mark.parametrize("label, prior", [(3, "cylinder"), (2, "box")])
def test_hidden_surface_is_added_on_the_true_one(rendered, label, prior):
    _, truth, cloud, plane = rendered
    obj = truth.object(label)
    pts = cloud.points[(truth.labels == label) & cloud.valid_mask()].astype(np.float64)
    done = complete_object(pts, label, cloud.points, plane.normal.astype(np.float64),
                           float(plane.offset))
    assert done.primitive == prior and len(done.added) > 200
    true = _true_surface(obj)
    d, _ = cKDTree(true).query(done.added)
    assert np.mean(d < 0.01) > 0.85
    # completing brings the true surface within reach: recall at 5 mm goes up
    before = np.mean(cKDTree(pts).query(true)[0] < 0.005)
    after = np.mean(cKDTree(np.concatenate([pts, done.added])).query(true)[0] < 0.005)
    assert after > before + 0.2


def test_nothing_is_added_where_the_sensor_saw_through(rendered):
    _, _, cloud, _ = rendered
    # a box floating in front of the table's visible middle: the table is seen behind it
    fake = box_surface(np.array([0.0, 0.05, 0.9]), np.eye(3), np.array([0.1, 0.1, 0.1]),
                       0.005)
    keep = hidden_samples(fake, cloud.points, 0.01)
    fx, _fy, cx, _cy = pinhole(cloud.points)
    assert abs(fx - 580) < 1 and abs(cx - 319.5) < 1
    front = fake[:, 2] < 0.86  # its face towards the camera: the table is seen beyond
    assert not keep[front].any()


def test_primitive_samples_are_on_their_surfaces():
    box = box_surface(np.zeros(3), np.eye(3), np.array([0.2, 0.1, 0.3]), 0.01)
    assert np.allclose(np.abs(box).max(axis=0), [0.1, 0.05, 0.15])
    cyl = cylinder_surface(np.zeros(3), np.array([0, 0, 1.0]), 0.05, 0.2, 0.01)
    r = np.hypot(cyl[:, 0], cyl[:, 1])
    assert r.max() <= 0.05 + 1e-9 and np.abs(cyl[:, 2]).max() <= 0.1 + 1e-9


def test_the_cell_reports_per_object_and_warns_without_a_plane(rendered):
    _, truth, cloud, plane = rendered
    cell = CompleteObjects()
    out = cell.process(cloud, truth.labels, plane, [{"label": 3, "occluded": 10,
                                                     "contour": 5, "missing": 1}])
    report = {r["label"]: r for r in out["report"]}
    assert set(report) == {2, 3, 4} and report[3]["boundary_pixels"]["occluded"] == 10
    assert report[3]["added_area_m2"] > 0.005
    warned = []
    cell.warn = warned.append
    assert cell.process(cloud, truth.labels, None, None)["completions"] == [] and warned


def test_completion_stays_behind_occluded_and_missing_boundaries(rendered):
    _, truth, cloud, plane = rendered
    b = classify_boundaries(cloud.points, truth.labels)
    may = hidden_region(truth.labels, b.classes, 3, cloud.valid_mask())
    # the can (3) goes on behind the box in front of it (4), not behind the table or
    # the background beyond its true contours
    assert (may[truth.labels == 3]).all() and may[truth.labels == 4].mean() > 0.5
    assert not may[truth.labels == 1].any() and not may[truth.labels == 2].any()
    both = CompleteObjects().process(cloud, truth.labels, plane, None, b)
    free = CompleteObjects().process(cloud, truth.labels, plane, None)
    added = {c.label: len(c.added) for c in both["completions"]}
    assert added[3] > 200  # the hidden half of the can is still added
    for c_free in free["completions"]:
        assert added[c_free.label] <= len(c_free.added)


def test_the_study_baselines_swap_in_with_the_same_ports(rendered):
    _, truth, cloud, plane = rendered
    hull = ConvexHullCompletion().process(cloud, truth.labels, plane, None)
    none = NoCompletion().process(cloud, truth.labels, plane, None)
    prior = CompleteObjects().process(cloud, truth.labels, plane, None)
    assert [c.label for c in hull["completions"]] == [c.label for c in prior["completions"]]
    assert all(len(c.added) == 0 for c in none["completions"])
    can = next(c for c in hull["completions"] if c.label == 3)
    assert can.primitive == "convex_hull" and len(can.added) > 50
    # the hull closes the can's visible arc with a flat chord: the prior does better
    true = _true_surface(truth.object(3))
    near_hull = np.mean(cKDTree(true).query(can.added)[0] < 0.01)
    near_prior = np.mean(cKDTree(true).query(
        next(c for c in prior["completions"] if c.label == 3).added)[0] < 0.01)
    assert near_prior > near_hull


def test_hull_samples_cover_a_cube_evenly():
    cube = np.array([[x, y, z] for x in (0, 0.1) for y in (0, 0.1) for z in (0, 0.1)],
                    float)
    s = hull_samples(cube, 0.005)
    assert abs(len(s) - 0.06 / 0.005 ** 2) < 5  # area 6 × 0.01 m²
    assert np.all((s >= -1e-9) & (s <= 0.1 + 1e-9))
    on_face = np.isclose(s, 0, atol=1e-9) | np.isclose(s, 0.1, atol=1e-9)
    assert on_face.any(axis=1).all()
    assert len(hull_samples(np.zeros((5, 3)), 0.005)) == 0  # flat: no hull


def test_the_report_says_which_boundary_parts_were_completed(rendered):
    _, truth, cloud, plane = rendered
    b = classify_boundaries(cloud.points, truth.labels)
    out = CompleteObjects().process(cloud, truth.labels, plane, b.summary(), b)
    report = {r["label"]: r for r in out["report"]}
    can = report[3]["completed_behind"]
    assert can["occluded"] >= 5  # the box in front of it
    assert can["occluded"] <= report[3]["boundary_pixels"]["occluded"]
    edges = completing_edges(truth.labels, b.classes, 3)
    assert edges.sum() == can["occluded"] + can["missing"]


def _wide_scene() -> Scene:
    """A can lying on its side and a cylinder standing on a box, each half hidden by a
    tall box in front of it (the shapes of the occlusion_wide family)."""
    top, _legs = families._table_parts(1.2, 0.8, 0.75, pedestal=False)
    lying = families._lying(cylinder_part(0.04, 0.16), 0.04)
    objs = [families._obj("table", [top], np.eye(4), [0.6, 0.4, 0.3], "support"),
            families._obj("lying", [lying], translation(-0.18, 0.0, 0.75), [0.2, 0.5, 0.8]),
            families._obj("composite", [box_part(0.12, 0.1, 0.06, (0, 0, 0.03)),
                                        cylinder_part(0.035, 0.1, (0, 0, 0.11))],
                          translation(0.15, 0.05, 0.75), [0.8, 0.2, 0.2]),
            families._obj("front", [box_part(0.05, 0.04, 0.25, (0, 0, 0.125))],
                          translation(0.12, -0.12, 0.75), [0.3, 0.8, 0.3]),
            families._obj("front2", [box_part(0.05, 0.04, 0.12, (0, 0, 0.06))],
                          translation(-0.15, -0.12, 0.75), [0.3, 0.8, 0.5])]
    cam = Camera(pose=look_at((0.0, -0.8, 1.25), (0.0, 0.0, 0.8)).tolist())
    return Scene(camera=cam, objects=objs)


@pytest.mark.parametrize("label, priors", [(2, {"lying_cylinder"}),
                                           (3, {"box_cylinder", "two_boxes"})])
def test_shapes_no_upright_primitive_fits_get_their_own_prior(label, priors):
    frame, truth = render_scene(_wide_scene(), seed=0)
    cloud = frame.to_cloud()
    plane = SupportPlane().process(OrganizedNormals().process(cloud)["cloud"], frame)["plane"]
    pts = cloud.points[(truth.labels == label) & cloud.valid_mask()].astype(np.float64)
    done = complete_object(pts, label, cloud.points, plane.normal.astype(np.float64),
                           float(plane.offset))
    assert done.primitive in priors
    report = json.loads(json.dumps(_as_dict(done, None)))  # the report writes it
    assert report["primitive"] == done.primitive and report["params"]
    d, _ = cKDTree(_true_surface(truth.object(label))).query(done.added)
    assert np.mean(d < 0.01) > 0.8  # the added surface is the object's


def test_nothing_is_added_when_no_prior_explains_the_points(rendered):
    _, _, cloud, plane = rendered
    rng = np.random.default_rng(0)  # a scatter no surface fits: points in a 20 cm cube
    blob = rng.uniform(-0.1, 0.1, (400, 3)) + [0.0, 0.1, 1.0]
    done = complete_object(blob, 9, cloud.points, plane.normal.astype(np.float64),
                           float(plane.offset), link=0.2)
    assert done.primitive == "none" and len(done.added) == 0


def test_the_priors_to_consider_are_a_param_and_an_unknown_one_is_refused(rendered):
    from pydantic import ValidationError
    _, truth, cloud, plane = rendered
    pts = cloud.points[(truth.labels == 3) & cloud.valid_mask()].astype(np.float64)
    done = complete_object(pts, 3, cloud.points, plane.normal.astype(np.float64),
                           float(plane.offset), priors=("box",))
    assert done.primitive == "box"  # the can, with only the box to choose
    with pytest.raises(ValidationError, match="'cone'"):
        CompleteObjects(priors=["box", "cone"])
