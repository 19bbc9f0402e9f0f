"""The overlap metric against hand-computed cases."""

import numpy as np
import pytest

from cells.evaluation.overlap import mosd_objects, overlap_score


def test_perfect_and_empty():
    truth = np.array([0, 2, 2, 3, 3])
    assert overlap_score(truth, truth).f == 1.0
    s = overlap_score(np.zeros(5, int), truth)
    assert s.f == 0.0 and s.f75 == 0.0 and s.objects == 2


def test_hand_computed_merge():
    truth = np.array([2, 2, 3, 3, 0, 0])
    pred = np.array([5, 5, 5, 5, 0, 0])  # one segment over two objects
    s = overlap_score(pred, truth)
    assert s.precision == pytest.approx(0.5) and s.recall == pytest.approx(0.5)
    assert s.per_object_f == pytest.approx([2 / 3, 0.0]) or \
        s.per_object_f == pytest.approx([0.0, 2 / 3])


def test_valid_mask_and_mosd_labels():
    labels = np.array([0, 1, 20, 21, 30])
    assert mosd_objects(labels, False).tolist() == [0, 0, 20, 21, 30]
    assert mosd_objects(labels, True).tolist() == [0, 0, 2, 2, 3]
    s = overlap_score(np.array([0, 0, 2, 2, 7]), mosd_objects(labels, True),
                      np.array([True] * 4 + [False]))
    assert s.f == 1.0 and s.objects == 1
