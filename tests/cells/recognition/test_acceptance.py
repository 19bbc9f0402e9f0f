"""The learned acceptance of pose hypotheses as shipped: it tells right poses from wrong ones
on bins it was not trained on."""

import numpy as np
import pytest

from cells.binpicking.training import AcceptanceSettings, training_data
from cells.recognition import acceptance
from cells.recognition.verify import Hypothesis


@pytest.fixture(scope="module")
def model():
    """The shipped acceptance (cells/trained/pose-acceptance.skops)."""
    return acceptance.load_model()


def test_features_are_the_verification_counts_and_their_shares():
    h = Hypothesis("part", np.eye(4), score=0.7, explained=np.arange(60), visible=100,
                   conflicts=5, clutter=10)
    h.pose[2, 3] = 1.1
    x = acceptance.hypothesis_features([h])
    assert x.shape == (1, len(acceptance.FEATURES))
    counts = len(acceptance.FEATURES) - len(acceptance.CUES)
    assert x[0, :counts].tolist() == [0.7, 60, 100, 5, 10, 0.05, 0.1, 0.6, 1.1]
    assert np.isnan(x[0, counts:]).all()  # no silhouette cues: unknown to the trees
    h.cues = np.arange(len(acceptance.CUES), dtype=float)
    assert acceptance.hypothesis_features([h])[0, counts:].tolist() == h.cues.tolist()
    assert acceptance.hypothesis_features([]).shape == (0, len(acceptance.FEATURES))


def test_right_poses_are_more_probable_on_bins_it_was_not_trained_on(model):
    samples = training_data(AcceptanceSettings(), seed=6100, scenes=2)  # trained from 7000
    x, y = np.concatenate([s.x for s in samples]), np.concatenate([s.y for s in samples])
    assert y.any() and (~y).any()
    from sklearn.metrics import roc_auc_score
    first = model.first.predict_proba(x)[:, 1]
    both = np.concatenate([model.second.predict_proba(acceptance.second_stage_features(
        s.x, model.first.predict_proba(s.x)[:, 1], s.models, s.colours, s.explained,
        model.reference))[:, 1] for s in samples])
    for prob in (first, both):
        assert prob[y].mean() > prob[~y].mean() + 0.3
        # the trees tell them apart better than the score alone (ROC AUC)
        assert roc_auc_score(y, prob) > roc_auc_score(y, x[:, 0]) - 0.02


def test_hypotheses_without_colour_get_the_first_stage_alone(model):
    hyps = [Hypothesis("part", np.eye(4), score=s, explained=np.arange(60), visible=100)
            for s in (0.3, 0.8)]
    first = model.first.predict_proba(acceptance.hypothesis_features(hyps))[:, 1]
    assert np.array_equal(acceptance.probabilities(model, hyps), first)
    for h, c in zip(hyps, ([0.5, 0.3, 0.2], [0.2, 0.3, 0.5])):
        h.colour = np.array(c)
    assert acceptance.probabilities(model, hyps).shape == (2,)
    assert np.array_equal(acceptance.probabilities(model, hyps, colour=False), first)
    assert acceptance.probabilities(model, []).shape == (0,)
