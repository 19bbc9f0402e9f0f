"""Descriptor matching: the brute-force nearest neighbours are a KD-tree's, exactly."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cells.recognition import correspondence as cg


@pytest.mark.parametrize("k", [1, 3])
def test_nearest_descriptors_are_the_kd_trees(k, monkeypatch):
    rng = np.random.default_rng(3)
    model = rng.random((700, 352))
    scene = rng.random((250, 352))
    scene[5] = np.nan  # a descriptor that could not be computed
    monkeypatch.setattr(cg, "BLOCK", 700 * 64)  # several blocks
    dist, idx = cg.nearest_descriptors(model, scene, k)
    finite = np.isfinite(scene).all(axis=1)
    tree_dist, tree_idx = cKDTree(model).query(scene[finite], k=k)
    assert np.array_equal(idx[finite].reshape(tree_idx.shape), tree_idx)
    np.testing.assert_allclose(dist[finite].reshape(tree_dist.shape), tree_dist, rtol=1e-12)
    assert np.isinf(dist[5]).all()


def test_match_keeps_close_pairs_and_applies_the_ratio_test():
    model = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    scene = np.array([[0.05, 0.0], [0.5, 0.5], [0.0, 0.0]])
    c = cg.match(model, scene, max_dist2=0.6)  # the all-zero scene descriptor: nothing
    assert c.scene_idx.tolist() == [0, 1] and c.model_idx.tolist() == [0, 0]  # tie: lowest
    assert c.dist2.tolist() == pytest.approx([0.0025, 0.5])
    assert cg.match(model, scene, max_dist2=0.3).scene_idx.tolist() == [0]
    strict = cg.match(model, scene, max_dist2=0.6, ratio=0.8)
    assert strict.scene_idx.tolist() == [0]  # scene 1 is as near all three
