"""The cell library's values survive a tap: PCD, PLY, NPZ and the tree format; a replayed
table-top back end gives the labels of the full run."""

import numpy as np

from cells.io.pcd import read_pcd
from cells.types import GroundTruth, Intrinsics, Mesh, ObjectTruth, PointCloud, RGBDFrame
from graphkit import load_graph
from graphkit.cell import RunContext
from graphkit.schedulers import SequentialScheduler
from graphkit.taps import TapRecorder, _loader, _writer_for, replay_graph
from tests.conftest import REPO


def _round_trip(value, tmp_path):
    kind, suffix, write = _writer_for(value)
    path = tmp_path / f"v{suffix}"
    write(path, value)
    return _loader({"type": kind}, "test")(path), suffix


def test_cell_types_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    cloud = PointCloud(rng.random((4, 5, 3)).astype(np.float32),
                       labels=np.arange(20, dtype=np.uint32).reshape(4, 5))
    back, suffix = _round_trip(cloud, tmp_path)
    assert suffix == ".pcd" and back.shape == (4, 5)
    assert np.array_equal(back.points, cloud.points) and np.array_equal(back.labels,
                                                                         cloud.labels)
    frame = RGBDFrame(rng.random((3, 4)).astype(np.float32), Intrinsics(4, 3, 5, 5, 2, 1.5),
                      pose=np.eye(4), index=7)
    back, suffix = _round_trip(frame, tmp_path)
    assert suffix == ".npz" and back.index == 7 and np.array_equal(back.depth, frame.depth)
    assert back.intrinsics == frame.intrinsics and np.array_equal(back.pose, np.eye(4))
    truth = GroundTruth(np.ones((3, 4), np.uint32),
                        [ObjectTruth(2, "mug", "cylinder", np.eye(4), None, 0.5, 12)])
    back, _ = _round_trip(truth, tmp_path)
    assert back.objects[0].model == "mug" and back.objects[0].pixels == 12
    mesh = Mesh(np.eye(3), np.array([[0, 1, 2]]))
    back, suffix = _round_trip(mesh, tmp_path)
    assert suffix == ".ply" and np.allclose(back.vertices, mesh.vertices)


def test_tabletop_back_end_replays_to_the_same_labels(tmp_path):
    graph = load_graph(REPO / "graphs" / "tabletop.yaml", overrides=["kinect.scenes=3"])
    taps = ["normals.cloud", "plane.plane", "prism.mask", "kinect.cloud", "kinect.frame"]
    recorder = TapRecorder(graph, taps, tmp_path / "full" / "taps")
    SequentialScheduler(observers=[recorder]).run(graph, context=RunContext(tmp_path / "full"))
    replayed = replay_graph(graph, {t: tmp_path / "full" / "taps" / t for t in taps})
    assert not {"kinect", "half", "normals", "plane", "prism"} & set(replayed.nodes)
    SequentialScheduler().run(replayed, context=RunContext(tmp_path / "again"))
    for i in range(3):
        name = f"labels/frame_{i:06d}.pcd"
        assert np.array_equal(read_pcd(tmp_path / "again" / name).labels,
                              read_pcd(tmp_path / "full" / name).labels)
