"""Keypoints and descriptors: the declared sizes, unit length, and invariance under a
rigid motion of a real scan (PCL's bun0.pcd)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cells.features import descriptors as D
from cells.features import keypoints as K
from cells.io.pcd import read_pcd


@pytest.fixture(scope="module")
def bunny(data_dir):
    from cells.o3d import open3d as o3d
    pts = read_pcd(data_dir / "pcl" / "bun0.pcd").finite().points.reshape(-1, 3)
    pts = pts.astype(np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.01, max_nn=30))
    pcd.orient_normals_towards_camera_location([0, 0, 0])
    normals = np.asarray(pcd.normals)
    rot = Rotation.from_euler("xyz", [0.4, -1.1, 2.0]).as_matrix()
    moved = pts @ rot.T + np.array([0.3, -0.2, 1.0])
    return pts, normals, moved, normals @ rot.T


@pytest.mark.parametrize("name, dim, fn", [
    ("shot", D.SHOT_DIM, lambda p, n, k: D.shot(p, n, k, 0.025)[0]),
    ("spin", D.SPIN_DIM, lambda p, n, k: D.spin_images(p, n, k, 0.025)),
    ("pfh", D.PFH_DIM, lambda p, n, k: D.pfh(p, n, k, 0.02)),
    ("fpfh", D.FPFH_DIM, lambda p, n, k: D.fpfh(p, n, k, 0.025))])
def test_descriptors_are_invariant_under_rigid_motion(bunny, name, dim, fn):
    pts, nrm, moved, moved_nrm = bunny
    kp = K.uniform_keypoints(pts, 0.01)
    a, b = fn(pts, nrm, kp), fn(moved, moved_nrm, kp)
    assert a.shape == (len(kp), dim)
    assert np.allclose(np.linalg.norm(a, axis=1), 1, atol=1e-4)
    _, nearest = cKDTree(b).query(a)
    assert np.mean(nearest == np.arange(len(kp))) > 0.97  # each finds itself after motion
    assert np.median(np.linalg.norm(a - b, axis=1)) < 1e-3


def test_shot_frames_are_rotated_with_the_surface(bunny):
    pts, nrm, moved, moved_nrm = bunny
    kp = K.uniform_keypoints(pts, 0.01)
    rot = Rotation.from_euler("xyz", [0.4, -1.1, 2.0]).as_matrix()
    fa = D.local_frames(pts, kp, 0.025)
    fb = D.local_frames(moved, kp, 0.025)
    agree = np.einsum("kij,kij->k", fa @ rot.T, fb) / 3  # 1 when fb = fa R^T
    assert np.mean(agree > 0.99) > 0.97


# Open3D's ISS thresholds eigenvalue ratios, so borderline points come and go under a
# motion (about 70 % kept on this sparse scan); the DoG extrema are stabler.
@pytest.mark.parametrize("detect, kept", [(lambda p: K.iss_keypoints(p, 0.01, 0.008), 0.6),
                                          (lambda p: K.sift_keypoints(p, 0.004), 0.9)])
def test_keypoints_are_repeatable_under_rigid_motion(bunny, detect, kept):
    pts, _, moved, _ = bunny
    a, b = detect(pts), detect(moved)
    assert len(a) > 5
    assert len(np.intersect1d(a, b)) >= kept * max(len(a), len(b))


def test_uniform_keypoints_one_per_voxel():
    pts = np.random.default_rng(0).random((2000, 3))
    kp = K.uniform_keypoints(pts, 0.25)
    assert len(kp) == 64 and len(np.unique(np.floor(pts[kp] / 0.25), axis=0)) == 64


def test_keypoints_without_support_are_dropped_on_scene_and_models():
    """An isolated point has no shape to describe: the descriptor cells drop keypoints with
    fewer than ``min_neighbors`` points in their support (as PCL leaves them undescribed),
    and the descriptors stay aligned with the keypoints that remain."""
    from cells.features.local_cells import SHOTDescriptors
    from cells.models.model import Model
    from cells.models.modelset import Features, ModelSet
    rng = np.random.default_rng(0)
    xy = rng.random((2000, 2)) * 0.1
    patch = np.column_stack([xy, 0.01 * np.sin(40 * xy[:, 0])])  # a curved 10 cm patch
    lonely = rng.random((30, 3)) * 3 + 1  # far from the patch and from each other
    points = np.vstack([patch, lonely])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    keypoints = np.concatenate([np.arange(0, 2000, 50), np.arange(2000, 2030)])
    scene = Features(points, normals, keypoints)
    model = Model("part", points, normals)
    cell = SHOTDescriptors(radius=0.03)
    out = cell.process(scene, {"part": Features(points, normals, keypoints)},
                       ModelSet([model]))
    for f in (out["features"], out["model_features"]["part"]):
        assert np.array_equal(f.keypoints, np.arange(0, 2000, 50))
        assert f.descriptors.shape == (40, D.SHOT_DIM) and len(f.frames) == 40
    kept = SHOTDescriptors(radius=0.03, min_neighbors=0).process(scene, {}, ModelSet([]))
    assert len(kept["features"].keypoints) == 70
