"""Planar patches and the poses of flat-lying parts from their one visible face."""

import numpy as np
from scipy.spatial.transform import Rotation

from cells.evaluation.pose_score import add_s
from cells.recognition.planar import flat_hypotheses, planar_patches
from cells.sim.parts import bin_part_models

RADIUS = 0.0045  # 1.5 × the 3 mm sampling


def _box(size=(0.06, 0.04, 0.008), step=0.003):
    """Points (N, 3) and outward normals of a box's six faces, centred at the origin."""
    pts, nrm = [], []
    half = np.array(size) / 2
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        ga = np.linspace(-half[a], half[a], round(2 * half[a] / step) + 1)
        gb = np.linspace(-half[b], half[b], round(2 * half[b] / step) + 1)
        grid = np.stack(np.meshgrid(ga, gb), -1).reshape(-1, 2)
        for sign in (-1, 1):
            p = np.zeros((len(grid), 3))
            p[:, a], p[:, b], p[:, axis] = grid[:, 0], grid[:, 1], sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    return np.vstack(pts), np.vstack(nrm)


def test_a_box_is_cut_into_its_six_faces_with_outward_normals_and_spreads():
    pts, nrm = _box()
    faces = planar_patches(pts, nrm, RADIUS, min_points=20)
    assert len(faces) == 6
    normals = np.array([f.normal for f in faces])
    assert np.allclose(np.abs(normals).max(axis=1), 1, atol=1e-6)
    assert np.allclose(normals.sum(axis=0), 0, atol=1e-6)  # opposite pairs
    top = next(f for f in faces if f.normal[2] > 0.99)
    assert np.allclose(top.centroid, [0, 0, 0.004], atol=1e-6)
    # a uniform rectangle's standard deviation along a side of length l is l / √12
    assert np.allclose(top.spreads, np.array([0.06, 0.04]) / np.sqrt(12), rtol=0.1)
    assert abs(top.axes[0][0]) > 0.99  # the long side first


def _lying_flat(model, seed):
    """A pose laying the model's largest face towards a camera 0.6 m above, turned at
    random about the view axis, and the scene points of that face alone (the part's
    sides lost with the floor, as in a bin)."""
    faces = planar_patches(model.points, model.normals, RADIUS, min_points=30)
    face = max(faces, key=lambda f: f.size)
    up = Rotation.align_vectors([[0, 0, -1]], [face.normal])[0]
    turn = Rotation.from_euler("z", np.random.default_rng(seed).uniform(0, 2 * np.pi))
    pose = np.eye(4)
    pose[:3, :3] = (turn * up).as_matrix()
    pose[:3, 3] = [0.02, -0.01, 0.6] - pose[:3, :3] @ face.centroid
    on_face = (model.normals @ face.normal > np.cos(np.radians(10))) & \
        (np.abs((model.points - face.centroid) @ face.normal) < 0.002)
    pts = model.points[on_face] @ pose[:3, :3].T + pose[:3, 3]
    nrm = model.normals[on_face] @ pose[:3, :3].T
    return faces, pose, pts, nrm


def test_a_part_lying_flat_is_posed_from_its_top_face_alone():
    rng = np.random.default_rng(3)
    for k, model in enumerate(bin_part_models()):
        faces, truth, pts, nrm = _lying_flat(model, seed=k)
        pts = pts + rng.normal(0, 0.0005, pts.shape)  # sensor noise, metres
        patches = planar_patches(pts, nrm, RADIUS)
        poses = flat_hypotheses(faces, patches)
        errors = [add_s(model.points, p, truth) for p in poses]
        assert min(errors) < 0.02 * model.diameter, model.name


def test_a_face_seen_only_in_part_poses_nothing():
    model = bin_part_models()[0]
    faces, truth, pts, nrm = _lying_flat(model, seed=0)
    centre = pts.mean(axis=0)
    axis = np.linalg.svd(pts - centre)[2][0]
    half = (pts - centre) @ axis > 0  # the other half hidden under another part
    patches = planar_patches(pts[half], nrm[half], RADIUS)
    poses = flat_hypotheses(faces, patches)
    errors = [add_s(model.points, p, truth) for p in poses]
    assert min(errors, default=np.inf) > 0.1 * model.diameter
