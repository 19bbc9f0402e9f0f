"""Point-to-point ICP on a grid of the scene (cells/recognition/grid_icp.py)."""

import numpy as np
from scipy.spatial.transform import Rotation

from cells.recognition.grid_icp import icp_stages


def _part_in_view(seed=0):
    """A bin part 0.8 m in front of the camera: its model, true pose, and the points the
    camera sees of it (noisy), as the scene."""
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[2]
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("xyz", [2.6, 0.3, -0.4]).as_matrix()
    truth[:3, 3] = [0.03, -0.02, 0.8]
    rng = np.random.default_rng(seed)
    seen = model.points @ truth[:3, :3].T + truth[:3, 3]
    facing = np.einsum("ij,ij->i", model.normals @ truth[:3, :3].T, -seen) > 0
    scene = seen[facing][::2] + rng.normal(0, 0.0007, (len(seen[facing][::2]), 3))
    return model, truth, scene


def _off(pose, truth):
    rel = truth[:3, :3].T @ pose[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1)))
    return angle, np.linalg.norm(pose[:3, 3] - truth[:3, 3]) * 1e3


def test_the_stages_bring_jittered_poses_home():
    model, truth, scene = _part_in_view()
    rng = np.random.default_rng(3)
    for _ in range(10):
        start = truth.copy()
        start[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix() @ truth[:3, :3]
        start[:3, 3] += rng.normal(0, 0.003, 3)
        pose = icp_stages(model.points, model.normals, scene, start, (0.01, 0.005, 0.003),
                          15, 2)
        angle, shift = _off(pose, truth)
        assert angle < 1.0 and shift < 1.0, (angle, shift)


def test_one_stage_takes_the_steps_open3ds_point_to_point_icp_takes():
    """On the same camera-facing points, distance and iterations, the pose is Open3D's
    registration_icp's (TransformationEstimationPointToPoint) to a micrometre."""
    from cells.o3d import open3d as o3d
    model, truth, scene = _part_in_view(1)
    start = truth.copy()
    start[:3, :3] = Rotation.from_rotvec([0.04, -0.03, 0.02]).as_matrix() @ truth[:3, :3]
    start[:3, 3] += [0.002, -0.003, 0.001]
    moved = model.points @ start[:3, :3].T + start[:3, 3]
    facing = np.einsum("ij,ij->i", model.normals @ start[:3, :3].T, -moved) > 0
    reg = o3d.pipelines.registration
    want = reg.registration_icp(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points[facing])),
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene)), 0.008, start,
        reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(max_iteration=6)).transformation
    pose = icp_stages(model.points, model.normals, scene, start, (0.008,), 6)
    angle, shift = _off(pose, np.asarray(want))
    assert angle < 1e-3 and shift < 1e-3
    assert _off(pose, truth)[0] < 0.6 * _off(start, truth)[0]  # it did move


def test_too_few_facing_points_or_no_scene_keep_the_pose():
    model, truth, scene = _part_in_view()
    start = truth.copy()
    start[:3, 3] += [0.002, 0, 0]
    assert np.array_equal(icp_stages(model.points, model.normals, scene, start, (0.01,), 5,
                                     min_points=len(model.points) + 1), start)
    assert np.array_equal(icp_stages(model.points, model.normals, scene[:0], start,
                                     (0.01,), 5), start)
    far = scene + [0.5, 0, 0]  # nothing within reach: nothing pairs up
    assert np.array_equal(icp_stages(model.points, model.normals, far, start, (0.01,), 5),
                          start)


def test_a_short_distance_over_a_wide_scene_keeps_the_grid_bounded():
    """Cells of 0.1 mm over a scene 2 m wide would be 10¹³: the grid grows its cells
    instead, and the nearest partners (and so the pose) are the same."""
    model, truth, scene = _part_in_view()
    wide = np.vstack([scene, [[-1.0, -1.0, 0.5], [1.0, 1.0, 1.5]]])  # two far points
    start = truth.copy()
    start[:3, 3] += [0.0004, 0, 0]
    near = icp_stages(model.points, model.normals, scene, start, (0.003, 0.001), 5)
    far = icp_stages(model.points, model.normals, wide, start, (0.003, 0.001), 5)
    tiny = icp_stages(model.points, model.normals, wide, start, (0.0001,), 5)
    assert np.allclose(near, far, atol=1e-9)
    assert _off(tiny, truth)[1] <= _off(start, truth)[1] + 1e-6
