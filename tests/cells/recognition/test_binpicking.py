"""Correspondence grouping, poses and verification; the bin-picking graph on PCL's real
milk-carton scene and on a simulated bin."""

import json

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cells.recognition import correspondence as cg
from cells.recognition.grid import PointGrid
from cells.recognition.verify import Hypothesis, score_hypothesis
from graphkit.cli import main
from tests.conftest import REPO


def _pose(seed):
    rng = np.random.default_rng(seed)
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = rng.uniform(-0.2, 0.2, 3) + [0, 0, 1]
    return t


def _synthetic(seed=0, n=40, outliers=60):
    """Model keypoints, scene keypoints and correspondences: n true ones, plus outliers."""
    rng = np.random.default_rng(seed)
    model = rng.uniform(-0.05, 0.05, (n + outliers, 3))
    truth = _pose(seed)
    scene = model @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.001, model.shape)
    scene[n:] = rng.uniform(-0.3, 0.3, (outliers, 3)) + [0, 0, 1]  # wrong matches
    corr = cg.Correspondences(np.arange(n + outliers), np.arange(n + outliers),
                              rng.random(n + outliers))
    return model, scene, corr, truth


def test_ransac_recovers_the_pose_despite_outliers():
    model, scene, _corr, truth = _synthetic()
    pose, inliers = cg.ransac_pose(model, scene, 0.005, 300)
    assert inliers[:40].mean() > 0.9 and inliers[40:].mean() < 0.1
    assert np.abs(pose - truth).max() < 0.01


def test_geometric_consistency_groups_the_true_correspondences():
    model, scene, corr, _ = _synthetic()
    groups = cg.group_geometric_consistency(corr, model, scene, 0.005, 5)
    best = max(groups, key=len)
    assert len(best) >= 35 and (best < 40).mean() > 0.95


def test_hough_groups_the_true_correspondences():
    model, scene, corr, truth = _synthetic(outliers=30)
    model_frames = Rotation.random(len(model), random_state=2).as_matrix()
    scene_frames = model_frames @ truth[:3, :3].T  # frames turn with the object
    scene_frames[40:] = Rotation.random(30, random_state=3).as_matrix()
    groups = cg.group_hough(corr, model, model_frames, model.mean(axis=0), scene,
                            scene_frames, 0.01, 5)
    best = max(groups, key=len)
    assert len(best) >= 30 and (best < 40).mean() > 0.95


def test_verification_prefers_the_true_pose():
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[0]
    truth = _pose(4)
    moved = model.points @ truth[:3, :3].T + truth[:3, 3]
    facing = np.einsum("ij,ij->i", model.normals @ truth[:3, :3].T, -moved) > 0
    scene = moved[facing]
    grid = PointGrid(scene, 0.003)
    wrong = truth.copy()
    wrong[:3, 3] += [0.02, 0, 0]
    good = score_hypothesis(Hypothesis("m", truth), model.points, model.normals, grid,
                            None, None, 0.003, 1.0)
    bad = score_hypothesis(Hypothesis("m", wrong), model.points, model.normals, grid,
                           None, None, 0.003, 1.0)
    assert good.score > 0.95 and bad.score < good.score - 0.3


def test_milk_carton_is_found_in_the_real_scene(tmp_path, data_dir, capsys):
    db = str(tmp_path / "M.sqlite")
    scene = str(data_dir / "pcl" / "milk_cartoon_all_small_clorox.pcd")
    assert main(["models", "add", "milk", str(data_dir / "pcl" / "milk.pcd"), "--db",
                 db]) == 0
    out = tmp_path / "run"
    assert main(["run", str(REPO / "graphs" / "bin_picking.yaml"), "-q", "--set",
                 "kinect.backend=pcd", "--set", f"kinect.path={scene}", "--arg",
                 f"models={db}", "--out", str(out)]) == 0
    detections = json.loads((out / "detections" / "frame_000000.json").read_text())
    assert [d["model"] for d in detections] == ["milk"]  # exactly one carton
    from cells.io.pcd import read_pcd
    from cells.models.db import ModelDB
    model = ModelDB(db).get("milk")
    pose = np.array(detections[0]["pose"])
    pts = read_pcd(scene).finite().points.reshape(-1, 3)
    d, _ = cKDTree(pts).query(model.points @ pose[:3, :3].T + pose[:3, 3])
    assert np.mean(d < 0.005) >= 0.8


def test_simulated_bin_runs_and_scores(tmp_path, capsys):
    out = tmp_path / "bin"
    assert main(["run", str(REPO / "graphs" / "bin_picking.yaml"), "-q", "--set",
                 "kinect.scenes=1", "--out", str(out)]) == 0
    line = json.loads((out / "scores.jsonl").read_text().splitlines()[0])
    assert line["frame"] == 0 and line["value"]["objects"] > 0
    assert 0 <= line["value"]["recall"] <= 1
    detections = json.loads((out / "detections" / "frame_000000.json").read_text())
    for d in detections:
        pose = np.array(d["pose"])
        assert pose.shape == (4, 4) and np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3),
                                                    atol=1e-6)


def test_point_pair_voting_recovers_a_pose():
    from cells.evaluation.pose_score import add_s
    from cells.features.keypoints import uniform_keypoints
    from cells.recognition import ppf
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[0]
    step = 0.05 * model.diameter
    sub = uniform_keypoints(model.points, step)
    table = ppf.build_model(model.points[sub], model.normals[sub], step, np.radians(12))
    truth = _pose(7)
    scene = model.points[sub] @ truth[:3, :3].T + truth[:3, 3]
    normals = model.normals[sub] @ truth[:3, :3].T
    poses, votes = ppf.vote(table, scene, normals, np.arange(0, len(scene), 5),
                            model.diameter)
    best = ppf.cluster_poses(poses, votes, 0.01, np.radians(15), 1)[0]
    assert add_s(model.points, best, truth) < 0.05 * model.diameter


def test_voting_without_parallel_normal_pairs_finds_a_part_lying_on_a_plane():
    from cells.evaluation.pose_score import add_s
    from cells.features.keypoints import uniform_keypoints
    from cells.recognition import ppf
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[2]
    step = 0.08 * model.diameter
    sub = uniform_keypoints(model.points, step)
    pts, nrm = model.points[sub], model.normals[sub]
    full = ppf.build_model(pts, nrm, step, np.radians(12))
    lean = ppf.build_model(pts, nrm, step, np.radians(12), np.radians(25))
    assert len(lean.keys) < len(full.keys)
    lo, count = lean.lookup(lean.keys)  # every stored key finds its own entries
    assert (lo <= np.arange(len(lean.keys))).all()
    assert (lo + count > np.arange(len(lean.keys))).all()
    truth = _pose(11)
    part = pts @ truth[:3, :3].T + truth[:3, 3]
    # a flat floor under it, facing the camera like the part's faces: clutter whose
    # pairs all have parallel normals
    g = np.arange(-0.1, 0.1, step)
    floor = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    floor = np.column_stack([floor + truth[:2, 3], np.full(len(floor), truth[2, 3] + 0.06)])
    scene = np.vstack([part, floor])
    normals = np.vstack([nrm @ truth[:3, :3].T, np.tile([0.0, 0, -1], (len(floor), 1))])
    poses, votes = ppf.vote(lean, scene, normals, np.arange(0, len(part), 3),
                            model.diameter)
    best = ppf.cluster_poses(poses, votes, 0.1 * model.diameter, np.radians(15), 1)[0]
    assert add_s(model.points, best, truth) < 0.05 * model.diameter


def test_a_part_posed_on_a_larger_face_has_the_surface_going_on_past_its_outline():
    from cells.recognition.verify import surface_beyond
    step = 0.003
    g = np.arange(-0.03, 0.03, step)
    patch = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    patch = np.column_stack([patch, np.full(len(patch), 1.0)])  # a 6 cm square at 1 m
    up = np.tile([0.0, 0, -1], (len(patch), 1))  # facing the camera
    big = np.arange(-0.1, 0.1, step)
    face = np.stack(np.meshgrid(big, big), -1).reshape(-1, 2)
    face = np.column_stack([face, np.full(len(face), 1.0)])
    on_face = surface_beyond(patch, up, face, np.tile([0.0, 0, -1], (len(face), 1)),
                             0.005, 0.015)
    alone = surface_beyond(patch, up, patch, up, 0.005, 0.015)
    assert alone == 0
    assert on_face > 0.5 * len(patch)  # a 1.5 cm band all around, minus the inlier


def test_a_posed_model_hides_part_of_itself_from_the_camera():
    from cells.recognition.verify import hidden_by_itself
    from cells.types import Intrinsics
    k = Intrinsics(640, 480, 580.0, 580.0, 319.5, 239.5)
    g = np.arange(-0.02, 0.02, 0.002)
    square = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    near = np.column_stack([square, np.full(len(square), 1.0)])  # a plate at 1 m
    far = np.column_stack([square, np.full(len(square), 1.05)])  # one 5 cm behind it
    beside = np.column_stack([square + [0.1, 0], np.full(len(square), 1.05)])
    points = np.vstack([near, far, beside])
    hidden = hidden_by_itself(points, np.ones(len(points), bool), k)
    n = len(square)
    assert not hidden[:n].any()
    assert hidden[n + n // 4: 2 * n - n // 4].mean() > 0.9  # behind the plate (inner part)
    assert not hidden[2 * n:].any()  # nothing in front of it
    assert not hidden_by_itself(points, np.zeros(len(points), bool), k).any()


def test_an_averaged_cluster_pose_is_a_rotation_between_its_members():
    from cells.recognition import ppf
    truth = _pose(5)
    rng = np.random.default_rng(0)
    members = []
    for _ in range(20):  # noisy candidates around one pose: ~2°, ~2 mm
        jitter = np.eye(4)
        jitter[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.035, 3)).as_matrix()
        jitter[:3, 3] = rng.normal(0, 0.002, 3)
        members.append(truth @ jitter)  # in the model frame
    poses, votes = np.array(members), rng.uniform(5, 10, 20)
    best = ppf.cluster_poses(poses, votes, 0.02, np.radians(20), 1)[0]
    mean = ppf.cluster_poses(poses, votes, 0.02, np.radians(20), 1, average=True)[0]
    assert np.allclose(mean[:3, :3] @ mean[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.linalg.det(mean[:3, :3]) > 0

    def angle(a):
        rel = a[:3, :3].T @ truth[:3, :3]
        return np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1))
    assert angle(mean) < angle(best)  # the mean of many is nearer than the best one
    assert np.linalg.norm(mean[:3, 3] - truth[:3, 3]) < 0.002


def test_self_occlusion_copes_with_points_at_the_camera_and_outside_the_image():
    from cells.recognition.verify import hidden_by_itself
    from cells.types import Intrinsics
    k = Intrinsics(640, 480, 580.0, 580.0, 319.5, 239.5)
    points = np.array([[0.0, 0, 1.0], [0.0, 0, 1.05], [1e3, -1e3, 1e-6], [5.0, 0, 0.5],
                       [0.0, 0, -1.0], [np.nan, 0, 1.0]])
    hidden = hidden_by_itself(points, np.ones(len(points), bool), k)
    assert hidden.tolist() == [False, True, False, False, False, False]
