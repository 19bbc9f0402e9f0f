"""The learned boundary classifier as shipped: it classifies the pixels the rules find, better
than the rules on scenes it was not trained on, and holds on real frames."""

from pathlib import Path

import numpy as np
import pytest

from cells.io.pcd import read_pcd
from cells.occlusion import learned
from cells.occlusion.boundaries import ClassifyBoundaries
from cells.occlusion.codes import MISSING, OCCLUDED
from cells.occlusion.rules import classify_boundaries
from cells.occlusion.truth import border_mask, true_classes
from cells.sim.families import make_scene
from cells.sim.kinect_model import KinectNoise
from cells.sim.render import SceneRenderer
from cells.types import Intrinsics, PointCloud

DATA = Path(__file__).resolve().parents[2] / "data" / "mosd"


@pytest.fixture(scope="module")
def model():
    """The shipped classifier (cells/trained/boundary-classifier.skops)."""
    return learned.load_model()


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
    out = learned.classify_learned(points, labels, model)
    assert ((out.classes > 0) == (rules > 0)).all()
    assert set(np.unique(out.classes)) <= {0, 1, 2, 3}
    assert (out.objects[out.classes > 0] == labels[out.classes > 0]).all()


def test_it_beats_the_rules_on_scenes_it_was_not_trained_on(model):
    preds, rule_preds, truths = [], [], []
    for seed in (500, 501, 502, 503):  # training uses seeds 10 000 on
        points, labels, truth = _scene(seed)
        keep = (truth > 0) & ~border_mask(truth.shape)
        preds.append(learned.classify_learned(points, labels, model).classes[keep])
        rule_preds.append(classify_boundaries(points, labels).classes[keep])
        truths.append(truth[keep])
    truth = np.concatenate(truths)
    ours = _f_scores(np.concatenate(preds), truth)
    rules = _f_scores(np.concatenate(rule_preds), truth)
    assert np.mean(ours) > np.mean(rules) + 0.02, (ours, rules)


def test_the_cell_runs_the_learned_method(model):
    points, labels, _ = _scene(501, registered=True)
    cell = ClassifyBoundaries(method="learned", registered=True)
    cell.start()
    out = cell.process(PointCloud(points), labels)
    expected = learned.classify_learned(points, labels, model, registered=True)
    assert (out["boundaries"].classes == expected.classes).all()
    assert {"label", "contour", "occluded", "missing"} <= set(out["summary"][0])


class _CallsAllOccluded:
    """A stand-in model whose trees call every boundary pixel occluded."""

    classes_ = np.array([1, 2, 3])

    def predict(self, x: np.ndarray) -> np.ndarray:
        return np.full(len(x), OCCLUDED)


def _flat_scene():
    """Background at 2 m; objects 2 (columns 20–59) and 3 (60–99) side by side at 1 m,
    touching at the same measured depth, rows 20–79."""
    k = Intrinsics(160, 120, 145.0, 145.0, 79.5, 59.5)
    z = np.full((120, 160), 2.0, np.float32)
    labels = np.ones((120, 160), np.int64)
    z[20:80, 20:100] = 1.0
    labels[20:80, 20:60], labels[20:80, 60:100] = 2, 3
    return k, z, labels


def test_a_contact_shows_no_occlusion_unless_the_measured_depths_do():
    k, z, labels = _flat_scene()
    points = (k.pixel_rays() * z[..., None]).astype(np.float32)
    weak = learned.unevidenced_contacts(points, labels)
    assert weak[25:75, 59].all() and weak[25:75, 60].all()  # neither is in front
    assert not weak[25:75, 20].any()  # the background beyond is no contact
    z[20:80, 60:100] -= 0.002  # object 3 now measured 1 mm nearer at the contact
    points = (k.pixel_rays() * z[..., None]).astype(np.float32)
    weak = learned.unevidenced_contacts(points, labels)
    assert not weak[25:75, 59].any() and weak[25:75, 60].all()
    z[20:80, 62:100] -= 0.05  # and 5 cm nearer two pixels on: a clear occluder
    z[20:80, 60:62] = np.nan  # with its edge pixels lost: no contact at all
    points = (k.pixel_rays() * z[..., None]).astype(np.float32)
    assert not learned.unevidenced_contacts(points, labels)[25:75, 59].any()


def test_the_evidence_checks_overrule_only_unsupported_occluded_verdicts():
    k, z, labels = _flat_scene()
    z[20:80, 100:110], labels[20:80, 100:110] = 1.5, 4  # object 4 behind, right of 3
    z[20:80, 100:104], labels[20:80, 100:104] = np.nan, 0  # the colour camera's strip
    points = (k.pixel_rays() * z[..., None]).astype(np.float32)
    model = _CallsAllOccluded()
    rules = classify_boundaries(points, labels, registered=True).classes
    raw = learned.classify_learned(points, labels, model, registered=True, evidence=False)
    assert ((raw.classes == OCCLUDED) == (rules > 0)).all()
    out = learned.classify_learned(points, labels, model, registered=True).classes
    assert (out[25:75, 104] == MISSING).all()  # object 4 goes on under the strip
    assert (out[25:75, 59] == rules[25:75, 59]).all()  # the contact: the rules decide
    assert (out[25:75, 60] == rules[25:75, 60]).all()
    assert (out[25:75, 99] == OCCLUDED).all()  # nothing speaks against these
    assert (out[20, 30:50] == OCCLUDED).all()


def test_on_a_real_frame_with_no_object_in_front_of_another_none_is_occluded():
    """mOSD learn29: objects beside each other, with the colour camera's strips between
    them. The shipped model, as users get it."""
    cloud = read_pcd(DATA / "learn29.pcd")
    raw = cloud.labels.astype(np.int64)
    objects = np.where(raw >= 20, raw // 10, np.where(raw > 0, 1, 0))
    model = learned.load_model()
    bare = learned.classify_learned(cloud.points, objects, model, registered=True,
                                    evidence=False).classes
    checked = learned.classify_learned(cloud.points, objects, model,
                                       registered=True).classes
    assert (bare == OCCLUDED).sum() > 10  # the trees take the colour strips for occlusion
    assert (checked == OCCLUDED).sum() == 0
