"""Support plane, prism, organized and Euclidean segmentation, merging parts, end to end."""

import json
import tempfile

import numpy as np
import pytest

from cells.evaluation.overlap import mosd_objects, overlap_score
from cells.geometry.plane import inside_hull
from cells.io.pcd import read_pcd
from cells.segmentation.cells import EuclideanClustering, PrismExtraction, SupportPlane
from cells.types import PointCloud
from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler
from tests.conftest import REPO

TABLETOP = REPO / "graphs" / "tabletop.yaml"


def _run(overrides, collect):
    graph = load_graph(TABLETOP, overrides=overrides)
    with tempfile.TemporaryDirectory() as out:
        result = SequentialScheduler().run(graph, context=RunContext(out), collect=collect)
        files = sorted(p.relative_to(out).as_posix()
                       for p in __import__("pathlib").Path(out).rglob("*.*"))
    return result, files


def _table_with_boxes():
    """Unorganized: a 1×1 m table at y = 0.5 (camera y down) and two boxes on it."""
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.5, 0.5, 4000), np.full(4000, 0.5),
                             rng.uniform(1.0, 2.0, 4000)])
    box1 = np.column_stack([rng.uniform(-0.2, -0.1, 500), rng.uniform(0.4, 0.49, 500),
                            rng.uniform(1.4, 1.5, 500)])
    box2 = box1 + (0.4, 0, 0.2)
    return PointCloud(np.concatenate([table, box1, box2]).astype(np.float32))


def test_support_plane_finds_the_table_and_its_hull():
    cloud = _table_with_boxes()
    plane = SupportPlane(threshold=0.01).process(cloud=cloud, frame=None)["plane"]
    np.testing.assert_allclose(np.abs(plane.normal), [0, 1, 0], atol=1e-3)
    assert plane.offset == pytest.approx(0.5, abs=1e-3)
    assert plane.inliers[:4000].mean() > 0.99 and not plane.inliers[4000:].any()
    assert inside_hull(np.array([[0.0, 0.5, 1.5], [0.9, 0.5, 1.5]]), plane.normal,
                       plane.hull).tolist() == [True, False]


def test_axis_constraint_rejects_walls():
    cloud = _table_with_boxes()
    wall = np.column_stack([np.random.default_rng(1).uniform(-1, 1, 20000),
                            np.random.default_rng(2).uniform(-1, 0.5, 20000),
                            np.full(20000, 2.5)]).astype(np.float32)
    both = PointCloud(np.concatenate([cloud.points, wall]))
    plane = SupportPlane(threshold=0.01).process(cloud=both, frame=None)["plane"]
    assert abs(plane.normal[1]) > 0.99  # the table, though the wall is bigger


def test_prism_and_euclidean_clustering_find_both_boxes():
    cloud = _table_with_boxes()
    plane = SupportPlane(threshold=0.005).process(cloud=cloud, frame=None)["plane"]
    mask = PrismExtraction(min_height=0.005).process(cloud=cloud, plane=plane)["mask"]
    assert mask[4000:].mean() > 0.9 and not mask[:4000].any()
    labels = EuclideanClustering(tolerance=0.03, min_size=50).process(
        cloud=cloud, mask=mask, plane=plane)["labels"]
    assert set(np.unique(labels[4000:4500])) <= {0, 2} and set(np.unique(labels[4500:])) \
        <= {0, 3}
    assert (labels[:4000] == 1).mean() > 0.99


def test_no_plane_gives_empty_labels():
    cloud = PointCloud(np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32))
    with pytest.warns(UserWarning, match="SupportPlane: no support plane found"):
        assert SupportPlane(min_inliers=90).process(cloud=cloud, frame=None)["plane"] is None
    assert not PrismExtraction().process(cloud=cloud, plane=None)["mask"].any()


def test_tabletop_graph_on_mosd_scene_separates_the_boxes(data_dir):
    path = data_dir / "mosd" / "learn12.pcd"
    result, files = _run(["kinect.backend=pcd", f"kinect.path={path}"],
                         ["full_labels.labels"])
    labels = result.collected["full_labels.labels"][0]
    truth = read_pcd(path)
    score = overlap_score(np.where(labels >= 2, labels, 0), mosd_objects(truth.labels, True),
                          truth.valid_mask())
    assert score.objects == 2 and score.f > 0.9 and min(score.per_object_f) > 0.9
    assert files == ["labels/frame_000000.pcd", "objects/frame_000000.json"]


def test_tabletop_mug_is_one_object(data_dir):
    path = data_dir / "pcl" / "table_scene_mug_stereo_textured.pcd"
    result, _ = _run(["kinect.backend=pcd", f"kinect.path={path}"],
                     ["full_labels.labels", "recognize.detections"])
    labels = result.collected["full_labels.labels"][0]
    assert set(np.unique(labels)) == {0, 1, 2}
    assert result.collected["recognize.detections"][0][0].model == "mug"


def test_tabletop_outputs_labelled_pcd_and_json(tmp_path, data_dir):
    from graphkit.cli import main
    path = data_dir / "mosd" / "learn6.pcd"
    assert main(["run", str(TABLETOP), "-q", "--out", str(tmp_path), "--set",
                 "kinect.backend=pcd", "--set", f"kinect.path={path}"]) == 0
    cloud = read_pcd(tmp_path / "labels" / "frame_000000.pcd")
    assert cloud.shape == (480, 640) and cloud.labels.max() >= 3
    objects = json.loads((tmp_path / "objects" / "frame_000000.json").read_text())
    assert len(objects) == cloud.labels.max() - 1
    assert {"centroid", "box", "class", "score", "primitive"} <= set(objects[0])


def test_tabletop_graph_on_the_simulated_kinect():
    result, _ = _run(["kinect.scenes=3", "kinect.seed=1005"],
                     ["full_labels.labels", "kinect.truth"])
    scores = []
    for labels, truth in zip(result.collected["full_labels.labels"],
                             result.collected["kinect.truth"]):
        gt = np.where(truth.labels >= 2, truth.labels, 0)
        scores.append(overlap_score(np.where(labels >= 2, labels, 0), gt,
                                    truth.labels > 0).f)
    assert np.mean(scores) > 0.6
