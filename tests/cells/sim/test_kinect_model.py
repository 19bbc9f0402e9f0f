"""Statistical acceptance of the Kinect v1 error model on constructed scenes."""

import numpy as np
import pytest

from cells.sim.kinect_model import (
    KinectNoise,
    axial_sigma,
    depth_step,
    expected_std,
    fast_normal,
    quantize,
)
from cells.sim.render import SceneRenderer
from tests.cells.conftest import facing_scene

ONLY_SHADOWS = KinectNoise(quantization=False, axial=False, lateral=False, grazing=False,
                           edges=False, range_limits=False)


@pytest.mark.parametrize("z", [1.0, 2.0, 3.0])
def test_plane_depth_std_matches_model(z):
    frame, _ = SceneRenderer(facing_scene(z)).render(KinectNoise(), np.random.default_rng(7),
                                                     truth=False)
    patch = frame.depth[140:340, 220:420]
    assert np.isfinite(patch).all()
    measured = float(patch.std())
    model = expected_std(z)
    assert abs(measured / model - 1) <= 0.25, (z, measured, model)
    assert abs(float(patch.mean()) - z) < 3 * model


def test_the_noise_scale_multiplies_the_axial_noise():
    scene = facing_scene(2.0)
    no_steps = {"quantization": False}
    stds = []
    for scale, scene_scale in ((1.0, 1.0), (2.0, 1.0), (1.0, 2.0)):
        scene.noise_scale = scene_scale
        frame, _ = SceneRenderer(scene).render(KinectNoise(scale=scale, **no_steps),
                                               np.random.default_rng(7), truth=False)
        stds.append(float(frame.depth[140:340, 220:420].std()))
    assert stds[1] / stds[0] == pytest.approx(2.0, rel=0.1)
    assert stds[2] == pytest.approx(stds[1], rel=1e-6)  # the scene's scale as the sensor's


def test_depths_lie_on_the_disparity_lattice():
    frame, _ = SceneRenderer(facing_scene(2.0)).render(KinectNoise(), np.random.default_rng(3),
                                                       truth=False)
    z = frame.depth[np.isfinite(frame.depth)]
    steps = 580.0 * 0.075 * 8 / z.astype(np.float64)
    assert np.abs(steps - np.rint(steps)).max() < 1e-3


def test_quantization_step_is_kinect_resolution():
    assert depth_step(1.0) == pytest.approx(2.87e-3, rel=0.01)
    z = np.linspace(1.0, 1.01, 1000, dtype=np.float32)
    assert len(np.unique(quantize(z, 580.0, 0.075, 8))) <= 5


@pytest.mark.parametrize("method", ["epipolar", "raycast"])
def test_box_edge_casts_shadow_of_predicted_width(method):
    z_box, z_wall = 1.0, 2.0
    scene = facing_scene(z_wall, box=(0.3, 0.1, 0.3), box_distance=z_box)
    noise = ONLY_SHADOWS.model_copy(update={"shadow_method": method})
    frame, _ = SceneRenderer(scene).render(noise, np.random.default_rng(0), truth=False)
    predicted = 580.0 * 0.075 * (1 / z_box - 1 / z_wall)  # 21.75 px
    widths = []
    for row in range(200, 280):
        nan_cols = np.flatnonzero(np.isnan(frame.depth[row]))
        assert len(nan_cols), "no shadow in a row through the box"
        assert nan_cols.max() < 320, "the shadow must be left of the box (projector at +x)"
        widths.append(len(nan_cols))
    assert abs(np.median(widths) - predicted) <= 2, (np.median(widths), predicted)


def test_shadow_width_holds_with_all_effects():
    scene = facing_scene(2.0, box=(0.3, 0.1, 0.3), box_distance=1.0)
    frame, _ = SceneRenderer(scene).render(KinectNoise(), np.random.default_rng(1),
                                           truth=False)
    band = [int(np.isnan(frame.depth[r, 100:320]).sum()) for r in range(200, 280)]
    assert abs(np.median(band) - 21.75) <= 2


@pytest.mark.parametrize("z", [0.4, 4.5])
def test_out_of_range_is_nan(z):
    frame, _ = SceneRenderer(facing_scene(z)).render(KinectNoise(), np.random.default_rng(0),
                                                     truth=False)
    assert np.isnan(frame.depth).all()


def test_every_effect_can_be_switched_off():
    scene = facing_scene(2.0, box=(0.3, 0.1, 0.3), box_distance=1.0)
    off = KinectNoise(quantization=False, axial=False, lateral=False, shadows=False,
                      grazing=False, edges=False, range_limits=False)
    renderer = SceneRenderer(scene)
    frame, _ = renderer.render(off, np.random.default_rng(0), truth=False)
    np.testing.assert_array_equal(frame.depth, renderer.ideal()["depth"])


def test_labels_agree_with_noise_free_render():
    scene = facing_scene(2.0, box=(0.3, 0.1, 0.3), box_distance=1.0)
    renderer = SceneRenderer(scene)
    ideal = renderer.ideal()["labels"]
    no_lateral = KinectNoise(lateral=False)
    frame, truth = renderer.render(no_lateral, np.random.default_rng(0))
    valid = np.isfinite(frame.depth)
    np.testing.assert_array_equal(truth.labels[valid], ideal[valid])
    assert (truth.labels[~valid] == 0).all()
    frame, truth = renderer.render(KinectNoise(), np.random.default_rng(0))
    valid = np.isfinite(frame.depth)
    assert (truth.labels[valid] == ideal[valid]).mean() > 0.99


def test_grazing_surfaces_return_nothing():
    noise = KinectNoise(grazing_angle=60.0)
    theta = np.full((4, 4), np.deg2rad(70.0), np.float32)
    from cells.sim.kinect_model import apply_depth_noise
    out = apply_depth_noise(np.ones((4, 4), np.float32), theta, 580.0, noise,
                            np.random.default_rng(0))
    assert np.isnan(out).all()


def test_axial_sigma_grows_with_range_and_angle():
    assert axial_sigma(np.float32(1.0), np.float32(0)) < axial_sigma(np.float32(3.0),
                                                                     np.float32(0))
    assert axial_sigma(np.float32(1.0), np.float32(0.2)) < axial_sigma(np.float32(1.0),
                                                                       np.float32(1.2))


def test_fast_normal_is_standard_normal_and_seeded():
    a = fast_normal(np.random.default_rng(5), (200_000,))
    b = fast_normal(np.random.default_rng(5), (200_000,))
    np.testing.assert_array_equal(a, b)
    assert abs(a.mean()) < 0.01 and abs(a.std() - 1) < 0.01


def test_noise_model_rejects_inverted_range():
    with pytest.raises(ValueError, match="min_range must be below max_range"):
        KinectNoise(min_range=5.0, max_range=4.0)


def test_registered_frames_leave_the_colour_cameras_strip_right_of_a_near_edge():
    z_box, z_wall = 1.0, 2.0
    scene = facing_scene(z_wall, box=(0.3, 0.1, 0.3), box_distance=z_box)
    renderer = SceneRenderer(scene)
    plain, _ = renderer.render(ONLY_SHADOWS, np.random.default_rng(0))
    noise = ONLY_SHADOWS.model_copy(update={"registered": True})
    frame, gt = renderer.render(noise, np.random.default_rng(0))
    predicted = 580.0 * 0.025 * (1 / z_box - 1 / z_wall)  # 7.25 px
    strips = []
    for row in range(200, 280):
        # (the last columns see what the depth camera's image did not reach: NaN too)
        right = np.flatnonzero(np.isnan(frame.depth[row, 320:600])) + 320
        assert len(right), "no strip right of the box in a registered frame"
        strips.append(len(right))
        assert not np.isnan(plain.depth[row, 320:]).any()  # the depth camera's own view
    assert abs(np.median(strips) - predicted) <= 1, (np.median(strips), predicted)
    # the frame, its truth and its pose are the colour camera's
    view = renderer.colour_view(0.025)
    assert np.allclose(frame.pose, view.cam_pose)
    assert np.allclose(frame.pose[:3, 3] - plain.pose[:3, 3], 0.025 * plain.pose[:3, 0])
    measured = np.isfinite(frame.depth)
    assert (gt.labels[measured] == view.ideal()["labels"][measured]).mean() > 0.99
    inside = np.isfinite(frame.depth) & np.isfinite(view.ideal()["depth"])
    assert np.abs(frame.depth[inside] - view.ideal()["depth"][inside]).max() < 1e-3


def test_registration_leaves_no_cracks_in_a_slanted_surface():
    from cells.sim.kinect_model import register_to_colour
    cols = np.arange(200, dtype=np.float32)
    depth = np.tile(0.8 + 0.004 * cols, (10, 1))  # 4 mm deeper per pixel to the right
    labels = np.ones(depth.shape, np.uint32)
    out, out_labels = register_to_colour(depth, labels, 580.0, 0.025)
    assert np.isfinite(out[:, 20:180]).all()
    assert (out_labels[:, 20:180] == 1).all()
