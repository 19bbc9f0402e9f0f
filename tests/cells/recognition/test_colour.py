"""Colour as bin-picking evidence: chromaticity, gated voting, scene consistency."""

import numpy as np

from cells.recognition import colour, ppf
from cells.types import PointCloud


def test_chromaticity_ignores_shading_and_leaves_dark_pixels_unknown():
    rgb = np.array([[200, 100, 50], [100, 50, 25], [10, 5, 2], [0, 0, 0]], np.uint8)
    c = colour.chromaticity(rgb)
    assert np.allclose(c[0], [200 / 350, 100 / 350, 50 / 350])
    assert np.allclose(c[0], c[1])  # the same paint in half the light
    assert np.isnan(c[2:]).all()  # too dark to tell


def test_scene_chromaticity_follows_the_points_scene_arrays_keeps():
    from cells.features.local_cells import scene_arrays
    rng = np.random.default_rng(0)
    pts = rng.random((6, 3))
    nrm = np.tile([0.0, 0.0, 1.0], (6, 1))
    pts[1] = np.nan
    nrm[4] = np.nan
    rgb = (np.arange(18).reshape(6, 3) * 10 + 60).astype(np.uint8)
    cloud = PointCloud(pts, rgb, nrm)
    kept, _ = scene_arrays(cloud)
    chroma = colour.scene_chromaticity(cloud)
    assert len(chroma) == len(kept) == 4
    assert np.allclose(chroma, colour.chromaticity(rgb[[0, 2, 3, 5]]))
    assert colour.scene_chromaticity(PointCloud(pts, None, nrm)) is None


def test_region_colour_is_the_median_of_the_known_points():
    chroma = np.array([[0.5, 0.3, 0.2], [0.6, 0.2, 0.2], [np.nan] * 3, [0.55, 0.25, 0.2]])
    assert np.allclose(colour.region_colour(chroma, np.array([0, 1, 2, 3])),
                       [0.55, 0.25, 0.2])
    assert np.isnan(colour.region_colour(chroma, np.array([2]))).all()
    assert np.isnan(colour.region_colour(chroma, None)).all()


def _box(rng, n, centre):
    """Points (n, 3) and outward normals on a 4 × 3 × 2 cm box's faces."""
    half = np.array([0.02, 0.015, 0.01])
    p = rng.uniform(-1, 1, (n, 3)) * half
    axis = rng.integers(0, 3, n)
    side = rng.choice([-1.0, 1.0], n)
    p[np.arange(n), axis] = side * half[axis]
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = side
    return p + centre, nrm


def test_gated_votes_are_the_votes_of_the_reference_points_own_colour():
    rng = np.random.default_rng(1)
    part, part_n = _box(rng, 600, np.zeros(3))
    other, other_n = _box(rng, 600, np.array([0.03, 0.0, 0.0]))  # touching, another colour
    table = ppf.build_model(part, part_n, 0.004, np.radians(12), np.radians(25))
    scene, scene_n = np.vstack([part, other]), np.vstack([part_n, other_n])
    chroma = np.vstack([np.tile([0.6, 0.3, 0.1], (600, 1)),
                        np.tile([0.2, 0.3, 0.5], (600, 1))])
    chroma[5] = np.nan  # an unknown colour pairs with anything: still the part's
    refs = np.arange(0, 600, 7)
    gated = ppf.vote(table, scene, scene_n, refs, 0.06, chroma=chroma,
                     max_chroma_difference=0.05)
    alone = ppf.vote(table, part, part_n, refs, 0.06)
    mixed = ppf.vote(table, scene, scene_n, refs, 0.06)
    assert np.array_equal(gated[1], alone[1]) and np.allclose(gated[0], alone[0])
    assert not np.array_equal(mixed[1], alone[1])  # the other box's pairs did vote


def _reference_consistency(models, colours, explained, first, reference=0.5,
                           max_shared=0.1):
    """The features read one pair at a time, as the docstring states them."""
    n = len(models)
    out = np.full((n, len(colour.CONSISTENCY)), np.nan)
    out[:, 0] = first
    for i in range(n):
        if explained[i] is None or not len(explained[i]) or np.isnan(colours[i]).any():
            continue
        refs = [j for j in range(n) if j != i and first[j] >= reference
                and explained[j] is not None and len(explained[j])
                and not np.isnan(colours[j]).any()
                and len(set(explained[i]) & set(explained[j]))
                <= max_shared * min(len(explained[i]), len(explained[j]))]
        own = [j for j in refs if models[j] == models[i]]
        others = [j for j in refs if models[j] != models[i]]
        if own:
            j = max(own, key=lambda k: (first[k], -k))
            out[i, 1], out[i, 2] = np.abs(colours[j] - colours[i]).sum(), first[j]
        if others:
            out[i, 3] = min(np.abs(colours[j] - colours[i]).sum() for j in others)
        if refs:
            out[i, 4] = out[i, 3] - out[i, 1]
    return out


def test_consistency_features_read_the_scene_as_their_definition_says():
    rng = np.random.default_rng(2)
    n = 60
    models = list(rng.choice(["peg_block", "step", "tee"], n))
    colours = rng.random((n, 3))
    colours[3] = np.nan
    explained = [np.unique(rng.integers(0, 3000, rng.integers(1, 200))) for _ in range(n)]
    explained[8] = None
    first = rng.random(n)
    got = colour.consistency_features(models, colours, explained, first)
    assert np.array_equal(got, _reference_consistency(models, colours, explained, first),
                          equal_nan=True)
    assert colour.consistency_features([], np.zeros((0, 3)), [], np.zeros(0)).shape == \
        (0, len(colour.CONSISTENCY))


def test_a_pose_in_its_models_colour_is_told_from_one_in_another_models():
    red, blue = np.array([0.6, 0.3, 0.1]), np.array([0.2, 0.3, 0.5])
    models = ["peg_block", "peg_block", "step", "step", "peg_block"]
    colours = np.array([red, red, blue, blue, blue])
    explained = [np.arange(k * 100, k * 100 + 50) for k in range(4)] + [np.arange(300, 340)]
    first = np.array([0.9, 0.8, 0.9, 0.3, 0.6])
    f = colour.consistency_features(models, colours, explained, first)
    # hypothesis 1: red like the confident peg_block 0, unlike the step 2
    assert f[1, 1] == 0 and f[1, 2] == 0.9 and f[1, 3] > 0.5
    # hypothesis 4, a peg_block on step 3's points, has step 2's colour, not its own
    assert f[4, 1] > 0.5 and f[4, 3] == 0 and f[4, 4] < 0
    # hypothesis 3 shares its points with 4: the blue peg_block 4 is no reference for it
    assert f[3, 1] == 0 and f[3, 3] > 0.5
