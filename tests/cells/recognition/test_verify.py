"""Choosing among hypotheses by the scene points they explain (cells/recognition/verify.py)."""

import numpy as np

from cells.recognition.verify import Hypothesis, distinct, select


def _hyp(name: str, score: float, points: range) -> Hypothesis:
    return Hypothesis(name, np.eye(4), score, explained=np.array(points))


def test_one_tier_keeps_what_select_keeps_best_first():
    hyps = [_hyp("a", 0.9, range(40)), _hyp("b", 0.5, range(30, 70)),
            _hyp("c", 0.7, range(10, 30)), _hyp("d", 0.2, range(100, 110)),
            _hyp("e", 0.1, range(0))]
    assert [h.model for h in distinct(hyps, 0.5)] == ["a", "b", "d"]
    assert [h.model for h in distinct(hyps, 0.5)] == \
        [h.model for h in select(hyps, -np.inf, 1, 0.5)]


def test_a_pose_covered_by_the_union_of_better_ones_gets_a_second_tier():
    """'right' shares under half of its points with each of two better wrong poses, but
    together they cover all of it: one tier drops it, two refine it after the first
    tier; a third pose on points covered twice is dropped in both."""
    hyps = [_hyp("wrong1", 0.8, range(30)), _hyp("wrong2", 0.7, range(30, 60)),
            _hyp("right", 0.6, range(10, 50)), _hyp("other", 0.3, range(200, 240)),
            _hyp("third", 0.2, range(15, 45))]
    assert [h.model for h in distinct(hyps, 0.5)] == ["wrong1", "wrong2", "other"]
    assert [h.model for h in distinct(hyps, 0.5, tiers=2)] == \
        ["wrong1", "wrong2", "other", "right"]
    assert distinct([], 0.5, tiers=2) == []


def test_ranked_by_expected_points_the_rival_explaining_more_of_a_part_wins():
    """Two rival poses of one part, about as probable: by probability the one explaining
    60 points is chosen and blocks the one explaining 100 (most of the same points); by
    probability × explained points the larger one is chosen instead. The threshold
    stays the gate: below it, no size gets a pose chosen; above it, the product is the
    order (0.3 × 300 points comes before 0.9 × 80)."""
    from cells.binpicking.choice import expected_points as _expected_points
    small, large = _hyp("small", 0.80, range(60)), _hyp("large", 0.78, range(100))
    unlikely = _hyp("unlikely", 0.30, range(200, 500))
    rival = _hyp("rival", 0.9, range(210, 290))
    hyps = [small, large, unlikely, rival]
    assert [h.model for h in select(hyps, 0.4, 1, 0.3)] == ["rival", "small"]
    assert [h.model for h in select(hyps, 0.4, 1, 0.3, rank=_expected_points)] == \
        ["large", "rival"]  # 'unlikely' is below the threshold
    assert [h.model for h in select(hyps, 0.2, 1, 0.3, rank=_expected_points)] == \
        ["unlikely", "large"]
