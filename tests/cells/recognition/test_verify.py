"""Choosing among hypotheses by the scene points they explain (cells/recognition/verify.py)."""

import numpy as np

from cells.recognition.verify import Hypothesis, distinct, select


def _hyp(name: str, score: float, points: range) -> Hypothesis:
    return Hypothesis(name, np.eye(4), score, explained=np.array(points))


def test_one_tier_keeps_what_select_keeps_best_first():
    hyps = [_hyp("a", 0.9, range(0, 40)), _hyp("b", 0.5, range(30, 70)),
            _hyp("c", 0.7, range(10, 30)), _hyp("d", 0.2, range(100, 110)),
            _hyp("e", 0.1, range(0))]
    assert [h.model for h in distinct(hyps, 0.5)] == ["a", "b", "d"]
    assert [h.model for h in distinct(hyps, 0.5)] == \
        [h.model for h in select(hyps, -np.inf, 1, 0.5)]


def test_a_pose_covered_by_the_union_of_better_ones_gets_a_second_tier():
    """'right' shares under half of its points with each of two better wrong poses, but
    together they cover all of it: one tier drops it, two refine it after the first
    tier; a third pose on points covered twice is dropped in both."""
    hyps = [_hyp("wrong1", 0.8, range(0, 30)), _hyp("wrong2", 0.7, range(30, 60)),
            _hyp("right", 0.6, range(10, 50)), _hyp("other", 0.3, range(200, 240)),
            _hyp("third", 0.2, range(15, 45))]
    assert [h.model for h in distinct(hyps, 0.5)] == ["wrong1", "wrong2", "other"]
    assert [h.model for h in distinct(hyps, 0.5, tiers=2)] == \
        ["wrong1", "wrong2", "other", "right"]
    assert distinct([], 0.5, tiers=2) == []
