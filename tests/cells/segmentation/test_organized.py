"""The organized segmentation's pieces: depth breaks with a depth-dependent step, fringes
rejoining their segment, depth-guided label upsampling, parts merged only when touching."""

import numpy as np

from cells.segmentation.cells import depth_guided_upsample
from cells.segmentation.organized import depth_breaks, depth_jump_map, label_segments


def _points(z: np.ndarray, f: float = 290.0) -> np.ndarray:
    h, w = z.shape
    u, v = np.meshgrid(np.arange(w) - w / 2, np.arange(h) - h / 2)
    return np.stack([u * z / f, v * z / f, z], axis=-1).astype(np.float32)


def test_the_separating_step_grows_with_depth_squared_beyond_its_reference_only():
    z = np.array([[0.5, 1.0, np.nan, 2.0]], np.float32)
    jump = depth_jump_map(z, 0.01, 1.0)
    # nearer: the same 1 cm as at the reference; NaN: as at the reference
    assert np.allclose(jump, [[0.02, 0.01, 0.01, 0.02]])
    assert np.allclose(jump * np.nan_to_num(z, nan=1.0), [[0.01, 0.01, 0.01, 0.04]])
    assert depth_jump_map(z, 0.01, 0.0) == 0.01
    assert np.allclose(depth_jump_map(z, 0.01, 1.0, most=0.015), [[0.015, 0.01, 0.01, 0.015]])
    # a 1.5 cm step at 1.2 m: a break for 1 % of the depth, not for the Kinect-like map
    z = np.full((6, 8), 1.2, np.float32)
    z[:, 4:] += 0.015
    assert depth_breaks(_points(z), 0.01)[:, 3:5].all()
    assert not depth_breaks(_points(z), depth_jump_map(z, 0.01, 0.75)).any()


def test_a_near_surface_is_not_cut_into_specks_by_the_sensors_noise_floor():
    # a wall at 0.55 m with the Kinect's noise there (1.25 mm, Nguyen 2012) × 1.3, as
    # the wide simulator draws: the tabletop graph's map (1 % at 0.75 m) keeps it whole
    rng = np.random.default_rng(3)
    z = (0.55 + rng.normal(0, 0.0016, (60, 80))).astype(np.float32)
    breaks = depth_breaks(_points(z), depth_jump_map(z, 0.01, 0.75), slope_ratio=3.0)
    assert breaks.mean() < 0.05
    labels = label_segments(np.ones(z.shape, bool), breaks, _points(z), min_size=60,
                            regrow=4, jump=depth_jump_map(z, 0.01, 0.75))
    assert (labels == 1).mean() > 0.99


def test_a_near_face_seen_at_a_steep_angle_is_not_cut_by_its_uneven_slope():
    # a face 0.5 to 0.7 m away, 5 mm deeper a pixel, where a fifth of the pixels report
    # their neighbour's depth (the Kinect's lateral noise at a steep angle)
    rng = np.random.default_rng(4)
    ideal = 0.5 + 0.005 * np.arange(40, dtype=np.float32)[None, :].repeat(30, axis=0)
    cols = np.clip(np.arange(40)[None, :] + (rng.random((30, 40)) < 0.2)
                   * rng.choice([-1, 1], (30, 40)), 0, 39)
    z = (np.take_along_axis(ideal, cols, axis=1)
         + rng.normal(0, 0.0012, ideal.shape)).astype(np.float32)
    jump = depth_jump_map(z, 0.01, 0.75)
    labels = label_segments(np.ones(z.shape, bool), depth_breaks(_points(z), jump, 3.0),
                            _points(z), min_size=60, regrow=64, jump=jump)
    assert (labels == 1).mean() > 0.95


def test_a_wide_band_of_cut_pixels_between_two_parts_is_shared_between_them():
    z = np.full((30, 60), 1.0, np.float32)
    mask = np.ones(z.shape, bool)
    cut = np.zeros(z.shape, bool)
    cut[:, 20:40] = True  # 20 px of cut (a noisy crease) between two parts
    labels = label_segments(mask, cut, _points(z), min_size=20, regrow=64, jump=0.01)
    left, right = labels[0, 0], labels[0, -1]
    assert left != right and left > 0 and right > 0
    assert (labels[:, :30] == left).all() and (labels[:, 30:] == right).all()
    # a short regrowth leaves the band's middle to be given whole to one of them
    short = label_segments(mask, cut, _points(z), min_size=20, regrow=4, jump=0.01)
    assert len(set(np.unique(short[:, 25:35]))) == 1


def test_a_speck_of_cut_pixels_no_part_reaches_is_no_object():
    z = np.full((30, 60), 1.0, np.float32)
    z[10:18, 40:48] = 0.95  # 64 px, 5 cm in front: flying pixels at an edge
    mask = np.ones(z.shape, bool)
    cut = np.zeros(z.shape, bool)
    cut[8:20, 38:50] = True  # all of it cut
    labels = label_segments(mask, cut, _points(z), min_size=60, regrow=64, jump=0.01)
    assert set(np.unique(labels)) == {0, 1} and (labels[10:18, 40:48] == 0).all()
    z[5:25, 30:55] = 0.95  # a cut-away object 4 × the smallest: one of its own
    cut[3:27, 28:57] = True
    labels = label_segments(mask, cut, _points(z), min_size=60, regrow=64, jump=0.01)
    inside = labels[5:25, 30:55]
    assert (inside == inside[0, 0]).all() and 0 < inside[0, 0] != labels[0, 0] > 0


def test_a_cut_away_face_attached_along_its_border_rejoins_its_segment():
    z = np.full((30, 40), 1.0, np.float32)
    mask = np.zeros((30, 40), bool)
    mask[5:25, 5:35] = True
    cut = np.zeros_like(mask)
    cut[5:25, 20:35] = True  # a steep face, every pixel of it cut
    labels = label_segments(mask, cut, _points(z), min_size=20, regrow=0, jump=0.01)
    assert set(np.unique(labels[mask])) == {1}  # one object, the face included
    mask[5:25, 19] = False  # hanging on by a one-pixel neck: clutter, not attached
    mask[14, 19] = True
    labels = label_segments(mask, cut, _points(z), min_size=20, regrow=0, jump=0.01)
    assert (labels[5:25, 20:35] == 0).all() and (labels[5:25, 5:19] == 1).all()


def test_upsampled_labels_follow_the_full_resolution_depth_edge():
    z = np.full((8, 8), 2.0, np.float32)
    z[:, :5] = 1.0  # the object ends after column 4, between two coarse samples
    coarse = np.zeros((4, 4), np.uint32)
    coarse[:, :3] = 2  # coarse samples at columns 0, 2, 4 are the object
    full = depth_guided_upsample(coarse, z)
    assert (full[:, :5] == 2).all() and (full[:, 5:] == 0).all()
    z[0, 0] = np.nan
    assert depth_guided_upsample(coarse, z)[0, 0] == 0


def test_far_away_the_smallest_object_is_the_same_area_not_the_same_pixels():
    from cells.segmentation.organized import size_floors
    labels = np.zeros((20, 20), np.int32)
    labels[:5, :5], labels[10:15, 10:15] = 1, 2
    z = np.where(labels == 1, 1.0, 3.0).astype(np.float32)
    floors = size_floors(labels, 2, z, 60, 1.5)
    assert floors[1] == 60 and np.isclose(floors[2], 60 * (1.5 / 3.0) ** 2)
    assert (size_floors(labels, 2, z, 60, 0.0) == 60).all()
    mask = labels > 0  # a 25-pixel object 3 m away is kept, as is no 25-pixel one at 1 m
    kept = label_segments(mask, np.zeros_like(mask), _points(z), 60, 0, 0.01, 1.5)
    assert (kept[10:15, 10:15] > 0).all() and (kept[:5, :5] == 0).all()
