"""Training the pose acceptance on few bins: folds that hold one class, or held-out bins
with no hypotheses, give trees and None scores, not an error from scikit-learn."""

import numpy as np

from cells.binpicking.training import AcceptanceSettings, SceneSamples, fit, held_out_scores
from cells.recognition.acceptance import FEATURES


def _bin(n: int, right: int, seed: int) -> SceneSamples:
    rng = np.random.default_rng(seed)
    x = rng.random((n, len(FEATURES)))
    y = np.arange(n) < right
    x[y, 0] += 1  # the right ones score higher
    colours = rng.dirichlet(np.ones(3), n)
    return SceneSamples(x, y, ["part"] * n, colours, [np.arange(i, i + 5) for i in range(n)],
                        [])


def test_few_bins_with_one_class_per_fold_still_train():
    samples = [_bin(40, 40, 0), _bin(40, 0, 1), _bin(0, 0, 2)]  # 3 bins, 5 folds
    acceptance = fit(AcceptanceSettings(iterations=5), samples)
    probability = acceptance.first.predict_proba(samples[0].x)[:, 1]
    assert probability.mean() > acceptance.first.predict_proba(samples[1].x)[:, 1].mean()


def test_held_out_bins_without_hypotheses_score_none():
    scores = held_out_scores(None, [_bin(0, 0, 3)])
    assert scores == {"hypotheses": 0, "right": 0, "auc_score": None,
                      "auc_first_stage": None, "auc_both_stages": None}
