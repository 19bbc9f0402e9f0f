"""Frame-to-model registration seeded by odometry, and OctoMap mapping."""

import numpy as np
import pytest

from cells.filters.smoothing import DepthSmoothing
from cells.mapping.octomap import FREE, OCCUPIED, UNKNOWN, OctoMapper
from cells.mapping.registration import RegisterFrames
from cells.sim.kinect_model import KinectNoise
from cells.sources.sim import SimSource
from cells.types import PointCloud
from graphkit import RunContext


@pytest.fixture(scope="module")
def tour():
    """The first 12 frames of the simulated office tour (drifting odometry)."""
    src = SimSource("office_tour", 0, 1, 50, KinectNoise())
    src.open()
    return [src.read(j) for j in range(12)]


def test_registration_beats_the_drifting_odometry(tour):
    reg, smooth = RegisterFrames(), DepthSmoothing()
    reg.start()
    errs, odo = [], []
    for s in tour:
        out = reg.process(smooth.process(s.cloud)["cloud"], s.frame)
        true = s.truth.camera_pose
        errs.append(np.linalg.norm(out["pose"][:3, 3] - true[:3, 3]))
        odo.append(np.linalg.norm(s.frame.pose[:3, 3] - true[:3, 3]))
        assert out["frame"].pose is out["pose"]
        assert abs(out["pose"][2, 3] - true[2, 3]) < 1e-9  # planar: height kept
    assert max(errs) < 0.02
    assert odo[-1] > 0.02 and errs[-1] < odo[-1] / 2
    fused = out["fused"]
    assert len(fused) > 10_000 and fused.normals is not None


def test_registration_starts_again_with_each_run(tour):
    reg = RegisterFrames()
    reg.start()
    first = reg.process(tour[0].cloud, tour[0].frame)["pose"]
    reg.process(tour[1].cloud, tour[1].frame)
    reg.start()
    assert np.array_equal(reg.process(tour[0].cloud, tour[0].frame)["pose"], first)
    assert RegisterFrames.sequential


def test_an_empty_frame_keeps_the_prediction_and_warns(tour):
    reg = RegisterFrames()
    reg.start()
    warned = []
    reg.warn = warned.append
    reg.process(tour[0].cloud, tour[0].frame)
    out = reg.process(PointCloud(np.zeros((0, 3), np.float32)), tour[1].frame)
    assert np.allclose(out["pose"], tour[1].frame.pose) and out["fitness"] == 0.0
    assert "fewer than" in warned[0]


def _wall_cloud():
    """A camera-frame wall 2 m ahead, 2 × 1.5 m, seen from the origin."""
    xs, ys = np.meshgrid(np.linspace(-1, 1, 120), np.linspace(-0.75, 0.75, 90))
    return PointCloud(np.stack([xs, ys, np.full_like(xs, 2.0)], -1).astype(np.float32))


def test_octomap_marks_hits_occupied_rays_free_and_the_rest_unknown(tmp_path):
    cell = OctoMapper(resolution=0.05, edge_margin=0)
    cell.start()
    cell.context = RunContext(tmp_path, "t")
    cell.start()
    pose = np.eye(4)
    for _ in range(3):
        occ_map = cell.process(_wall_cloud(), pose)["map"]
    q = occ_map.query(np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, 3.0],
                                [5.0, 5.0, 5.0]]))
    assert q.tolist() == [OCCUPIED, FREE, UNKNOWN, UNKNOWN]
    centres = occ_map.occupied_centers()
    assert np.abs(centres[:, 2] - 2.0).max() <= 0.05  # the wall's cells, centred on it
    cell.stop()
    import pyoctomap
    tree = pyoctomap.OcTree(0.05)
    assert tree.readBinary(str(tmp_path / "map.bt"))
    from cells.io.pcd import read_pcd
    assert len(read_pcd(tmp_path / "map_occupied.pcd")) == len(centres)


def test_octomap_ground_filter_and_pose_checks(tmp_path):
    floor = PointCloud(np.array([[x, 1.0, z] for x in np.linspace(-1, 1, 20)
                                 for z in np.linspace(1, 3, 20)], np.float32))
    pose = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 1.0], [0, 0, 0, 1]], float)
    cell = OctoMapper(resolution=0.05, filter_ground=True, file=None, cloud_file=None)
    cell.start()
    cell.start()
    assert len(cell.process(floor, pose)["map"].occupied_centers()) == 0  # z = 0: floor
    with pytest.raises(ValueError, match="4x4"):
        cell.process(floor, np.eye(3))


def test_octomap_params_are_checked():
    with pytest.raises(Exception, match="prob_hit"):
        OctoMapper(prob_hit=0.4)
    with pytest.raises(Exception, match="file"):
        OctoMapper(file="../outside.bt")
