"""Fusing several registered frames of one view into the current organized frame."""

import numpy as np
import pytest

from cells.mapping.accumulate import AccumulateFrames, fuse_depth
from cells.sim.families import make_scene
from cells.sim.kinect_model import KinectNoise
from cells.sim.render import SceneRenderer


def _errors(depth: np.ndarray, ideal: np.ndarray) -> tuple[float, int]:
    """(median absolute depth error in metres, dropouts) on the surfaces within 2.5 m."""
    near = np.isfinite(ideal) & (ideal < 2.5)
    return float(np.nanmedian(np.abs(depth - ideal)[near])), int((~np.isfinite(depth)
                                                                  & near).sum())


@pytest.fixture(scope="module")
def renderer():
    return SceneRenderer(make_scene("occlusion", 3))


def test_four_frames_halve_the_noise_and_fill_dropouts(renderer):
    ideal = renderer.ideal()["depth"]
    cell = AccumulateFrames(frames=4)
    cell.start()
    for k in range(4):
        frame, _ = renderer.render(KinectNoise(), np.random.default_rng([3, k]))
        single = frame.to_cloud()
        out = cell.process(single)
    assert out["frames"] == 4 and out["cloud"].shape == single.shape
    err_single, holes_single = _errors(single.points[..., 2], ideal)
    err_fused, holes_fused = _errors(out["cloud"].points[..., 2], ideal)
    assert err_fused < 0.65 * err_single
    assert holes_fused < 0.8 * holes_single


def test_a_moved_camera_is_registered_before_fusing(renderer):
    pose = renderer.cam_pose.copy()
    cell = AccumulateFrames(frames=2)
    cell.start()
    frame, _ = renderer.render(KinectNoise(), np.random.default_rng([3, 0]))
    cell.process(frame.to_cloud())
    moved = pose.copy()
    moved[:3, 3] += moved[:3, :3] @ np.array([0.015, 0.0, 0.0])  # 1.5 cm to the right
    renderer.set_camera(moved)
    try:
        frame, _ = renderer.render(KinectNoise(), np.random.default_rng([3, 1]))
        ideal = renderer.ideal()["depth"]
        single = frame.to_cloud()
        out = cell.process(single)
    finally:
        renderer.set_camera(pose)
    assert out["frames"] == 2
    assert _errors(out["cloud"].points[..., 2], ideal)[0] < 0.85 * _errors(
        single.points[..., 2], ideal)[0]


def test_another_view_starts_again_and_one_frame_passes_through(renderer):
    cell = AccumulateFrames(frames=3)
    cell.start()
    frame, _ = renderer.render(KinectNoise(), np.random.default_rng([3, 0]))
    cell.process(frame.to_cloud())
    other, _ = SceneRenderer(make_scene("tabletop", 11)).render(
        KinectNoise(), np.random.default_rng(0))
    assert cell.process(other.to_cloud())["frames"] == 1
    single = frame.to_cloud()
    assert AccumulateFrames(frames=1).process(single)["cloud"] is single
    assert AccumulateFrames.keeps_state(AccumulateFrames.Params(frames=3))
    assert not AccumulateFrames.keeps_state(AccumulateFrames.Params(frames=1))


def test_fusion_keeps_agreeing_depths_only():
    ref = np.array([[1.0, np.nan, 2.0]], np.float32)
    a = np.array([[1.004, 1.5, 2.5]], np.float32)
    b = np.array([[0.996, 1.502, np.nan]], np.float32)
    fused = fuse_depth(ref, [a, b], 0.01)
    assert np.allclose(fused, [[1.0, 1.501, 2.0]], atol=1e-6)
