"""The learned boundary classifier: trained on simulated scenes, cached, and better than the
rules on scenes it was not trained on."""

import numpy as np
import pytest

from cells.occlusion import learned
from cells.occlusion.boundaries import ClassifyBoundaries, classify_boundaries
from cells.occlusion.truth import border_mask, true_classes
from cells.sim.families import make_scene
from cells.sim.kinect_model import KinectNoise
from cells.sim.render import SceneRenderer
from cells.types import PointCloud

SMALL = learned.TrainingSettings(scenes=12, iterations=60)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A small model trained once for these tests, in a cache of their own."""
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRAPHKIT_CACHE", str(cache))
        mp.setattr(learned.cached, "_LOADED", {})
        yield learned.load_model(SMALL, quiet=True), cache


def _scene(seed: int, registered: bool = False):
    renderer = SceneRenderer(make_scene("occlusion", seed))
    noise = KinectNoise(registered=registered)
    frame, gt = renderer.render(noise, np.random.default_rng([seed, 0]))
    view = renderer.colour_view(noise.colour_offset) if registered else renderer
    ideal = view.ideal()
    return frame.to_cloud().points, gt.labels, true_classes(gt.labels, ideal["labels"],
                                                            ideal["depth"])


def _f_scores(pred: np.ndarray, truth: np.ndarray) -> list[float]:
    out = []
    for k in (1, 2, 3):
        tp = ((pred == k) & (truth == k)).sum()
        p, r = tp / max((pred == k).sum(), 1), tp / max((truth == k).sum(), 1)
        out.append(2 * p * r / (p + r) if p + r else 0.0)
    return out


def test_it_classifies_exactly_the_boundary_pixels_the_rules_find(model):
    points, labels, _ = _scene(500)
    rules = classify_boundaries(points, labels).classes
    out = learned.classify_learned(points, labels, model[0])
    assert ((out.classes > 0) == (rules > 0)).all()
    assert set(np.unique(out.classes)) <= {0, 1, 2, 3}
    assert (out.objects[out.classes > 0] == labels[out.classes > 0]).all()


def test_it_beats_the_rules_on_scenes_it_was_not_trained_on(model):
    preds, rule_preds, truths = [], [], []
    for seed in (500, 501, 502, 503):  # training uses seeds 10 000 on
        points, labels, truth = _scene(seed)
        keep = (truth > 0) & ~border_mask(truth.shape)
        preds.append(learned.classify_learned(points, labels, model[0]).classes[keep])
        rule_preds.append(classify_boundaries(points, labels).classes[keep])
        truths.append(truth[keep])
    truth = np.concatenate(truths)
    ours = _f_scores(np.concatenate(preds), truth)
    rules = _f_scores(np.concatenate(rule_preds), truth)
    assert np.mean(ours) > np.mean(rules) + 0.02, (ours, rules)


def test_the_model_is_cached_by_a_key_over_its_settings_and_sources(model, monkeypatch):
    _, cache = model
    monkeypatch.setenv("GRAPHKIT_CACHE", str(cache))
    key = learned.model_key(SMALL)
    assert (cache / f"boundary-classifier-{key}.pkl").exists()
    assert learned.model_key(learned.TrainingSettings(scenes=13, iterations=60)) != key
    monkeypatch.setattr(learned.cached, "_LOADED", {})
    monkeypatch.setattr(learned, "train", lambda settings: pytest.fail("retrained"))
    assert learned.load_model(SMALL, quiet=True) is not None  # read from the cache


def test_a_damaged_cache_file_is_trained_again(model, monkeypatch, tmp_path):
    monkeypatch.setenv("GRAPHKIT_CACHE", str(tmp_path))
    monkeypatch.setattr(learned.cached, "_LOADED", {})
    path = tmp_path / f"boundary-classifier-{learned.model_key(SMALL)}.pkl"
    path.write_bytes(b"not a model")
    monkeypatch.setattr(learned, "train", lambda settings: model[0])
    assert learned.load_model(SMALL, quiet=True) is model[0]
    assert path.stat().st_size > 100  # replaced by the trained model


def test_the_cell_runs_the_learned_method(model, monkeypatch):
    monkeypatch.setattr(learned, "load_model", lambda: model[0])
    points, labels, _ = _scene(501, registered=True)
    cell = ClassifyBoundaries(method="learned", registered=True)
    cell.start()
    out = cell.process(PointCloud(points), labels)
    expected = learned.classify_learned(points, labels, model[0], registered=True)
    assert (out["boundaries"].classes == expected.classes).all()
    assert {"label", "contour", "occluded", "missing"} <= set(out["summary"][0])
