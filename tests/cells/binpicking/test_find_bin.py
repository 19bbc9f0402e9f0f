"""FindBin: the bin's interior found from the depth image alone, at any yaw and camera
tilt, so a recording with no camera pose is cropped as a simulated one is."""

import dataclasses

import numpy as np
import pytest

from cells.binpicking.find_bin import FindBin
from cells.filters.basic import CropBox
from cells.sim.families import bin_scene
from cells.sim.render import render_scene
from cells.sim.scene import look_at, rot_z


def _view(seed: int, yaw: float, eye: tuple[float, float, float]):
    """A simulated bin turned by ``yaw`` (radians) about the vertical, seen from
    ``eye`` (world, m) looking at its centre."""
    scene = bin_scene(seed)
    turn = rot_z(yaw)
    objects = [o.model_copy(update={"pose": (turn @ o.matrix).tolist()})
               for o in scene.objects]
    camera = scene.camera.model_copy(update={"pose": look_at(np.array(eye), np.zeros(3),
                                                             up=(0.0, 1.0, 0.0)).tolist()})
    scene = scene.model_copy(update={"objects": objects, "camera": camera})
    frame, _ = render_scene(scene, seed=seed)
    return frame, turn


@pytest.mark.parametrize("seed, yaw, eye", [
    (5000, 0.0, (0.02, -0.01, 1.1)),  # as the simulator's bins are seen
    (5001, np.radians(35), (0.30, -0.25, 1.0)),  # turned, the camera tilted 26°
    (5002, np.radians(-60), (-0.2, 0.35, 0.95)),
])
def test_the_bin_is_found_where_it_is(seed, yaw, eye):
    frame, turn = _view(seed, yaw, eye)
    cloud = frame.to_cloud()
    unposed = dataclasses.replace(frame, pose=None)
    out = FindBin().process(cloud, unposed)
    found = out["bin"]
    assert np.allclose(found.size[:2], [0.40, 0.30], atol=0.012)
    world_bin = frame.pose @ found.pose  # the found bin frame in the world
    assert np.linalg.norm(world_bin[:2, 3]) < 0.01  # the interior's centre
    assert world_bin[:3, 2] @ [0, 0, 1] > np.cos(np.radians(2))  # z up
    x = world_bin[:3, 0]
    turned = turn[:3, 0]
    assert abs(x @ turned) > np.cos(np.radians(2))  # along the long side (either way)
    # the frame is posed in the bin's frame: its box crops the bin's interior
    cropped = CropBox(min=[-1, -1, -1], max=[1, 1, 1]).process(cloud, out["frame"],
                                                                out["box"])["cloud"]
    kept = cropped.points[np.isfinite(cropped.points).all(axis=-1)]
    in_world = kept @ frame.pose[:3, :3].T + frame.pose[:3, 3]
    local = (in_world - turn[:3, 3]) @ turn[:3, :3]  # in the bin's own frame
    assert len(kept) > 1000
    # of the walls (0.40 × 0.30 inside), only the depth noise's few millimetres are kept
    assert (np.abs(local[:, 0]) < 0.205).all() and (np.abs(local[:, 1]) < 0.155).all()
    on_walls = (np.abs(local[:, 0]) > 0.2) | (np.abs(local[:, 1]) > 0.15)
    assert on_walls.mean() < 0.01


def test_a_known_pose_passes_untouched_unless_asked():
    frame, _ = _view(5000, 0.0, (0.02, -0.01, 1.1))
    cloud = frame.to_cloud()
    assert FindBin().process(cloud, frame) == {"frame": frame}
    again = FindBin(find="always").process(cloud, frame)
    assert "box" in again and not np.array_equal(again["frame"].pose, frame.pose)


def test_no_bin_no_box_and_a_warning():
    frame, _ = _view(5000, 0.0, (0.02, -0.01, 1.1))
    flat = frame.to_cloud()
    flat.points[..., 2] = 1.0  # a wall-less plane
    with pytest.warns(UserWarning, match="no bin found"):
        out = FindBin().process(flat, dataclasses.replace(frame, pose=None))
    assert set(out) == {"frame"}


def test_a_recording_without_pose_is_cropped_to_the_bin_found(tmp_path):
    """bin_picking_ppf.yaml on a PCD recording of a simulated bin (no camera pose): the
    bin is found and cropped (no "nothing cropped"), and parts are detected."""
    from cells.io.pcd import write_pcd
    from cells.sim.kinect_model import KinectNoise
    from cells.sources.sim import SimSource
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import SequentialScheduler
    from tests.conftest import REPO
    source = SimSource("bin", 5000, 1, 1, KinectNoise())
    source.open()
    write_pcd(tmp_path / "bin.pcd", source.read(0).cloud)
    graph = load_graph(REPO / "graphs" / "bin_picking_ppf.yaml",
                       overrides=["kinect.backend=pcd", f"kinect.path={tmp_path / 'bin.pcd'}",
                                  "poses/accept.method=score"])
    context = RunContext(tmp_path / "out", graph.name)
    result = SequentialScheduler().run(graph, context=context,
                                       collect=["bin.box", "poses/select.detections"])
    warnings = "\n".join(context.warning_lines())
    assert "nothing cropped" not in warnings and "no bin found" not in warnings
    box = result.collected["bin.box"][0]
    assert np.allclose(box["max"][:2], [0.195, 0.145], atol=0.008)
    assert len(result.collected["poses/select.detections"][0]) >= 3


def test_clutter_that_is_no_bin_gives_none_not_an_error():
    """Random points, a plane with a few boxes on it, a handful of points: no bin, and
    no exception."""
    from cells.binpicking.find_bin import find_bin
    rng = np.random.default_rng(3)
    plane = np.column_stack([rng.uniform(-0.5, 0.5, (2, 20000)).T, np.ones(20000)])
    up = np.tile([0.0, 0.0, -1.0], (20000, 1))
    boxes = plane[:3000] - [0, 0, 0.05]
    cases = [(rng.normal(size=(5000, 3)), rng.normal(size=(5000, 3))),
             (np.vstack([plane, boxes]), np.vstack([up, up[:3000]])),
             (plane[:50], up[:50]), (np.zeros((0, 3)), np.zeros((0, 3)))]
    for points, normals in cases:
        assert find_bin(points, normals / np.linalg.norm(normals, axis=1, keepdims=True)
                        if len(normals) else normals, rng) is None
