"""Batched refinement and image scores of many pose hypotheses (cells/recognition/batch.py)."""

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cells.recognition.batch import (
    ProjectiveAssociation,
    batch_icp,
    image_scores,
    scene_mask,
)
from cells.recognition.grid import PointGrid
from cells.recognition.verify import Hypothesis, score_hypothesis
from cells.types import Intrinsics

K = Intrinsics(640, 480, 580.0, 580.0, 319.5, 239.5)


def _posed_part(seed=0):
    """A bin part under a pose 1 m in front of the camera, facing it, and its points."""
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[1]
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("xyz", [0.4, -0.3, 0.2]).as_matrix()
    truth[:3, 3] = [0.02, -0.01, 1.0]
    rng = np.random.default_rng(seed)
    scene = model.points @ truth[:3, :3].T + truth[:3, 3]
    normals = model.normals @ truth[:3, :3].T
    facing = np.einsum("ij,ij->i", normals, -scene) > 0
    scene = scene[facing] + rng.normal(0, 0.0005, (facing.sum(), 3))
    return model, truth, scene, normals[facing]


def _jittered(truth, n, angle, shift, seed=1):
    rng = np.random.default_rng(seed)
    out = np.repeat(truth[None], n, 0)
    for k in range(n):
        out[k, :3, :3] = Rotation.from_rotvec(rng.normal(0, angle, 3)).as_matrix() @ \
            truth[:3, :3]
        out[k, :3, 3] += rng.normal(0, shift, 3)
    return out


def _depth_image(points):
    """The nearest depth per pixel of points (N, 3) in K's image, each splatted over
    3 × 3 pixels (the samples are sparser than the pixels), NaN elsewhere."""
    depth = np.full((K.height, K.width), np.inf)
    u = np.round(K.fx * points[:, 0] / points[:, 2] + K.cx).astype(int)
    v = np.round(K.fy * points[:, 1] / points[:, 2] + K.cy).astype(int)
    for dv in range(-1, 2):
        for du in range(-1, 2):
            np.minimum.at(depth, (v + dv, u + du), points[:, 2])
    depth[~np.isfinite(depth)] = np.nan
    return depth


def _errors(poses, truth):
    rel = np.einsum("ji,njk->nik", truth[:3, :3], poses[:, :3, :3])
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return angle, np.linalg.norm(poses[:, :3, 3] - truth[:3, 3], axis=1) * 1e3


def test_batched_point_to_plane_steps_bring_every_hypothesis_home():
    model, truth, scene, normals = _posed_part()
    start = _jittered(truth, 30, np.radians(3), 0.003)
    moved = batch_icp(start, model.points[::8], model.normals[::8], cKDTree(scene), scene,
                      normals, tuple(np.geomspace(0.012, 0.003, 5)))
    angle0, shift0 = _errors(start, truth)
    angle, shift = _errors(moved, truth)
    assert np.median(angle0) > 3 and np.median(shift0) > 3  # degrees, mm
    assert np.median(angle) < 1 and np.median(shift) < 1
    assert (angle < angle0).mean() > 0.9
    assert np.allclose(moved[:, :3, :3] @ moved[:, :3, :3].transpose(0, 2, 1), np.eye(3))


def test_projective_steps_bring_the_hypotheses_near_enough_for_the_final_icp():
    """Partners by pixel instead of by KD-tree: coarser (about 1.7° and 0.5 mm left here,
    against 0.6° and 0.2 mm), which the final ICP of the few refined ones takes up."""
    model, truth, scene, normals = _posed_part()
    start = _jittered(truth, 30, np.radians(3), 0.003)
    association = ProjectiveAssociation(scene, K, (K.height, K.width))
    moved = batch_icp(start, model.points[::8], model.normals[::8], cKDTree(scene), scene,
                      normals, tuple(np.geomspace(0.012, 0.003, 5)),
                      association=association)
    angle0, shift0 = _errors(start, truth)
    angle, shift = _errors(moved, truth)
    assert np.median(angle) < 2.5 and np.median(shift) < 1  # degrees, mm
    assert (angle < angle0).mean() > 0.8 and (shift < shift0).mean() > 0.9


def test_the_projective_partner_is_the_point_at_the_pixel_within_reach():
    k = Intrinsics(40, 30, 40.0, 40.0, 19.5, 14.5)
    near = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]])
    behind = np.array([[0.0, 0.0, 1.5]])  # on the same ray as near[0]: hidden by it
    association = ProjectiveAssociation(np.vstack([near, behind]), k, (30, 40), grow=1)
    probes = np.array([[0.0, 0.0, 1.002], [0.1, 0.0, 1.0], [0.0, 0.0, 1.3],
                       [0.026, 0.0, 1.0], [0.2, 0.0, 1.0], [0.0, 0.0, -1.0]])
    # its own pixel; the other point; the same pixel but 30 cm off; one pixel off (the
    # gap is filled); 4 pixels from any point; behind the camera
    assert association(probes, 0.03).tolist() == [0, 1, -1, 0, -1, -1]
    assert association(probes[3:4], 0.02).tolist() == [-1]  # 2.6 cm from its partner
    assert association(probes[2:3], 0.5).tolist() == [0]  # the nearer point wins its pixel


def test_a_hypothesis_with_nothing_near_it_keeps_its_pose():
    model, truth, scene, normals = _posed_part()
    away = truth.copy()
    away[:3, 3] += [0.5, 0, 0]
    moved = batch_icp(away[None], model.points[::8], model.normals[::8], cKDTree(scene),
                      scene, normals, (0.01, 0.005))
    assert np.array_equal(moved[0], away)


def test_image_scores_rank_like_the_kd_tree_score():
    model, truth, scene, _ = _posed_part()
    depth = _depth_image(scene)
    behind = truth.copy()
    behind[:3, 3] += [0, 0, 0.03]  # sunk 3 cm into what the sensor saw: hidden
    through = truth.copy()
    through[:3, 3] += [0, 0, -0.03]  # 3 cm in front: the sensor saw through it
    aside = truth.copy()
    aside[:3, 3] += [0.01, 0, 0]  # 1 cm aside: partly explained
    poses = np.stack([truth, behind, through, aside])
    pts, nrm = model.points[::4], model.normals[::4]
    score, pixels = image_scores(poses, pts, nrm, depth, K, 0.01, 1.0,
                                 scene_mask(scene, K, depth.shape))
    grid = PointGrid(scene, 0.01)
    reference = [score_hypothesis(Hypothesis(model.name, p), pts, nrm, grid, depth,
                                  K, 0.01, 1.0, self_occlusion=True).score for p in poses]
    assert score[0] > 0.8
    assert score[1] < 0.1 and score[2] < -0.5
    assert score[0] > score[3] > score[1]
    assert np.allclose(score[:3], reference[:3], atol=0.12)
    assert np.argsort(score).tolist() == np.argsort(reference).tolist()
    assert len(pixels[0]) > 10 * max(len(pixels[1]), 1)


def _numpy_image_scores(poses, points, normals, depth, intrinsics, inlier, weight, mask,
                        block=3, margin=0.01):
    """The plain numpy reading of ``image_scores`` (all poses' points at once)."""
    rot, shift = poses[:, :3, :3], poses[:, :3, 3]
    p = points @ rot.transpose(0, 2, 1) + shift[:, None]
    facing = ((normals @ rot.transpose(0, 2, 1)) * p).sum(-1) < 0
    z = p[..., 2]
    rows, cols = depth.shape
    u = np.rint(intrinsics.fx * p[..., 0] / z + intrinsics.cx)
    v = np.rint(intrinsics.fy * p[..., 1] / z + intrinsics.cy)
    inside = facing & (z > 0) & (u >= 0) & (u < cols) & (v >= 0) & (v < rows)
    blocks = -(-cols // block)
    cell = np.where(inside, (v // block) * blocks + u // block, -1).astype(np.int64)
    hidden = np.zeros_like(inside)
    for h in range(len(poses)):
        near = {}
        for c, depth_h in zip(cell[h][inside[h]], z[h][inside[h]]):
            near[c] = min(near.get(c, np.inf), depth_h)
        hidden[h][inside[h]] = [d > near[c] + margin for c, d in
                                zip(cell[h][inside[h]], z[h][inside[h]])]
    facing &= ~hidden
    inside &= ~hidden
    pixel = np.where(inside, v * cols + u, 0).astype(np.int64)
    seen = np.where(inside, depth.reshape(-1)[pixel], np.nan)
    explained = (np.abs(seen - z) < inlier) & mask.reshape(-1)[pixel]
    conflict = (seen > z + inlier) & ~explained
    score = (explained.sum(1) - weight * conflict.sum(1)) / np.maximum(facing.sum(1), 1)
    return score, [np.unique(pixel[h][explained[h]]) for h in range(len(poses))]


def test_image_scores_are_those_of_the_plain_numpy_reading():
    """The numba pass gives every pose the score and explained pixels that projecting
    all poses' points at once in numpy gives: poses near and far from the truth, some
    partly out of the image, one behind the camera."""
    model, truth, scene, _ = _posed_part()
    depth = _depth_image(scene)
    poses = np.concatenate([_jittered(truth, 30, 0.05, 0.004),
                            _jittered(truth, 10, 0.5, 0.3, seed=2)])
    poses[-1, 2, 3] = -0.5  # behind the camera
    pts, nrm = model.points[::3], model.normals[::3]
    mask = scene_mask(scene, K, depth.shape)
    score, pixels = image_scores(poses, pts, nrm, depth, K, 0.006, 1.0, mask)
    want, want_pixels = _numpy_image_scores(poses, pts, nrm, depth, K, 0.006, 1.0, mask)
    assert np.allclose(score, want, atol=1e-9)
    assert all(np.array_equal(a, b) for a, b in zip(pixels, want_pixels))
    assert (score > 0.5).sum() >= 10 and (score < 0.1).sum() >= 5  # both kinds


def test_the_floor_explains_nothing_outside_the_scene_mask():
    model, truth, scene, _ = _posed_part()
    depth = _depth_image(scene)
    pts, nrm = model.points[::4], model.normals[::4]
    nothing = np.zeros(depth.shape, bool)
    seen, _ = image_scores(truth[None], pts, nrm, depth, K, 0.01, 1.0)
    masked, pixels = image_scores(truth[None], pts, nrm, depth, K, 0.01, 1.0, nothing)
    assert seen[0] > 0.8 and masked[0] == 0 and len(pixels[0]) == 0


def test_points_a_pose_hides_behind_itself_leave_its_image_score():
    g = np.arange(-0.02, 0.0201, 0.002)
    square = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    plate = np.column_stack([square, np.zeros(len(square))])
    model = np.vstack([plate, plate + [0, 0, 0.05]])  # two plates 5 cm apart
    normals = np.tile([0.0, 0, -1], (len(model), 1))  # both face the camera
    pose = np.eye(4)
    pose[2, 3] = 1.0
    depth = _depth_image(plate + [0, 0, 1.0])  # the sensor sees the front plate only
    with_it, _ = image_scores(pose[None], model, normals, depth, K, 0.005, 1.0)
    without, _ = image_scores(pose[None], model, normals, depth, K, 0.005, 1.0,
                              self_occlusion=False)
    assert with_it[0] > 0.9  # the hidden plate is not the sensor's to see
    assert 0.4 < without[0] < 0.6


def test_the_normal_equations_are_those_of_the_stacked_jacobians():
    """The one-pass accumulation equals JᵀJ and −Jᵀr of the point-to-plane Jacobians
    J = [s × n_t, n_t] over the pairs that count: a partner within reach, the model point
    facing the camera, the two normals agreeing."""
    from cells.recognition.batch import _normal_equations
    rng = np.random.default_rng(3)
    h, m, n = 4, 50, 300
    scene = rng.normal(0, 0.05, (n, 3)) + [0, 0, 1.0]
    scene_n = rng.normal(size=(n, 3))
    scene_n /= np.linalg.norm(scene_n, axis=1)[:, None]
    src = rng.normal(0, 0.05, (h, m, 3)) + [0, 0, 1.0]
    src_n = rng.normal(size=(h, m, 3))
    src_n /= np.linalg.norm(src_n, axis=2)[..., None]
    idx = rng.integers(-1, n, (h, m))  # −1: no partner within reach
    lhs, rhs, pairs = _normal_equations(src, src_n, idx, scene, scene_n, 0.2)
    t, tn = scene[idx], scene_n[idx]
    use = (idx >= 0) & ((src_n * src).sum(-1) < 0) & ((tn * src_n).sum(-1) > 0.2)
    jac = np.concatenate([np.cross(src, tn), tn], axis=2) * use[..., None]
    residual = ((src - t) * tn).sum(-1)
    assert (pairs == use.sum(1)).all() and 0 < pairs.min() < m
    np.testing.assert_allclose(lhs, jac.transpose(0, 2, 1) @ jac, atol=1e-12)
    np.testing.assert_allclose(rhs, -(jac.transpose(0, 2, 1) @ residual[..., None])[..., 0],
                               atol=1e-12)
