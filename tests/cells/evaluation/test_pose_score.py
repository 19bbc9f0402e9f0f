"""PoseScore: recall and precision against pose truth; nothing at all without it."""

import numpy as np
import pytest

from cells.evaluation.pose_score import PoseScore
from cells.models.model import Model
from cells.models.modelset import ModelSet
from cells.types import Detection, GroundTruth, ObjectTruth


def _models() -> ModelSet:
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.03, 0.03, (200, 3))
    return ModelSet([Model("part", points, points / np.linalg.norm(points, axis=1,
                                                                      keepdims=True))])


def _truth(poses: list[np.ndarray]) -> GroundTruth:
    return GroundTruth(np.zeros((4, 4), np.uint32),
                       [ObjectTruth(2 + i, "part", "part", p, visible_fraction=0.9)
                        for i, p in enumerate(poses)])


def test_a_right_and_a_wrong_detection_score_half_precision_full_recall():
    pose = np.eye(4)
    pose[:3, 3] = (0, 0, 1)
    wrong = pose.copy()
    wrong[0, 3] += 0.05
    out = PoseScore().process([Detection("part", pose), Detection("part", wrong)],
                              _truth([pose]), _models())
    m = out["metrics"]
    assert (m["recall"], m["precision"], m["objects"], m["correct"]) == (1.0, 0.5, 1, 1)


@pytest.mark.parametrize("truth", [None, GroundTruth(np.full((4, 4), 2, np.uint32))])
def test_a_frame_without_pose_truth_has_no_metrics(truth):
    """A recording's labels (no object poses) or no truth: the metrics are absent, not a
    recall of 1.0 and a precision of 0.0."""
    with pytest.warns(UserWarning, match="no pose truth"):
        out = PoseScore().process([Detection("part", np.eye(4))], truth, _models())
    assert out == {}
