"""Training the boundary classifier (``learned.py``) on simulated occlusion scenes against
their noise-free truth (``truth.py``), and scoring it on scenes held out from training.

Only ``tools/train_models.py`` runs this; the cells read the shipped result.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cells import artifacts
from cells.occlusion.learned import NAME, boundary_features, classify_learned
from cells.occlusion.rules import classify_boundaries
from cells.occlusion.truth import border_mask, true_classes

TRAIN_SEED = 10_000  # tools/eval_occlusion.py scores seeds below 10 000
HELD_OUT_SEED = 20_000
RETRAIN = f"python tools/train_models.py {NAME}"
SOURCES = ("occlusion/codes.py", "occlusion/rules.py", "occlusion/learned.py",
           "occlusion/training.py", "occlusion/truth.py", "geometry/image.py",
           "sim/kinect_model.py", "sim/render.py", "sim/families.py", "sim/build.py",
           "sim/scene.py", "sim/meshes.py")


@dataclass(frozen=True)
class TrainingSettings:
    """What the classifier is trained on and how (part of the data key)."""

    scenes: int = 200
    seed: int = TRAIN_SEED
    registered_every: int = 2  # every n-th scene registered to the colour camera
    # colour camera offsets cycled over the registered scenes (m): wider ones give the
    # wide strips that nearer and farther objects far apart leave
    colour_offsets: tuple[float, ...] = (0.025, 0.05, 0.075)
    iterations: int = 200
    leaves: int = 31
    learning_rate: float = 0.1
    held_out: int = 20  # scenes from HELD_OUT_SEED scored for the card


@dataclass
class Scene:
    """One simulated frame: points (H, W, 3), object labels (H, W), true classes (H, W)."""

    points: np.ndarray
    labels: np.ndarray
    truth: np.ndarray
    registered: bool


def render_scene(seed: int, registered: bool, colour_offset: float = 0.025) -> Scene:
    """The occlusion-family scene ``seed`` through the Kinect model, with its true
    boundary classes (seen from the colour camera when ``registered``)."""
    from cells.sim.families import make_scene
    from cells.sim.kinect_model import KinectNoise
    from cells.sim.render import SceneRenderer
    noise = KinectNoise(registered=registered, colour_offset=colour_offset)
    renderer = SceneRenderer(make_scene("occlusion", seed))
    frame, gt = renderer.render(noise, np.random.default_rng([seed, 0]))
    view = renderer.colour_view(noise.colour_offset) if registered else renderer
    ideal = view.ideal()
    return Scene(frame.to_cloud().points, gt.labels,
                 true_classes(gt.labels, ideal["labels"], ideal["depth"]), registered)


def _scenes(settings: TrainingSettings, progress: Callable[[], None]):
    for k in range(settings.scenes):
        registered = k % settings.registered_every == settings.registered_every - 1
        offsets = settings.colour_offsets
        offset = offsets[(k // settings.registered_every) % len(offsets)]
        yield render_scene(settings.seed + k, registered, offset)
        progress()


def training_data(settings: TrainingSettings,
                  progress: Callable[[], None] = lambda: None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Features and true classes of the boundary pixels of ``settings.scenes`` simulated
    occlusion scenes (image border left out); ``progress`` is called after each scene."""
    xs_, ys_ = [], []
    for scene in _scenes(settings, progress):
        rules = classify_boundaries(scene.points, scene.labels,
                                    registered=scene.registered).classes
        x, rows, cols = boundary_features(scene.points, scene.labels, rules,
                                          scene.registered)
        keep = ((scene.truth > 0) & ~border_mask(scene.truth.shape))[rows, cols]
        xs_.append(x[keep])
        ys_.append(scene.truth[rows, cols][keep])
    return np.concatenate(xs_), np.concatenate(ys_)


def f_scores(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """F-measure per boundary class (contour, occluded, missing) of predicted classes."""
    out = {}
    for k, name in ((1, "contour"), (2, "occluded"), (3, "missing")):
        tp = ((pred == k) & (truth == k)).sum()
        p, r = tp / max((pred == k).sum(), 1), tp / max((truth == k).sum(), 1)
        out[name] = round(float(2 * p * r / (p + r)) if p + r else 0.0, 4)
    return out


def held_out_scores(model: Any, settings: TrainingSettings) -> dict[str, Any]:
    """Per-class F of the classifier and of the rules alone on ``settings.held_out``
    scenes from ``HELD_OUT_SEED`` (every other one registered)."""
    ours, rules, truths = [], [], []
    for k in range(settings.held_out):
        scene = render_scene(HELD_OUT_SEED + k, registered=k % 2 == 1)
        keep = (scene.truth > 0) & ~border_mask(scene.truth.shape)
        ours.append(classify_learned(scene.points, scene.labels, model,
                                     scene.registered).classes[keep])
        rules.append(classify_boundaries(scene.points, scene.labels,
                                         registered=scene.registered).classes[keep])
        truths.append(scene.truth[keep])
    truth = np.concatenate(truths)
    return {"scenes": f"occlusion seeds {HELD_OUT_SEED}..{HELD_OUT_SEED + settings.held_out - 1}",
            "f_learned": f_scores(np.concatenate(ours), truth),
            "f_rules": f_scores(np.concatenate(rules), truth)}


def data_key(settings: TrainingSettings = TrainingSettings()) -> str:
    """Hash of the settings and the source of the modules that shape the data."""
    return artifacts.data_key(asdict(settings), SOURCES)


def train(settings: TrainingSettings = TrainingSettings(),
          progress: Callable[[], None] = lambda: None) -> tuple[Any, artifacts.Card]:
    """Fit the classifier on freshly rendered scenes and score it on held-out ones (the
    data key is taken first: it names the code the data came from)."""
    key = data_key(settings)
    x, y = training_data(settings, progress)
    model = artifacts.fit_trees(x, y, settings.iterations, settings.leaves,
                                settings.learning_rate)
    card = artifacts.Card(
        name=NAME, settings=asdict(settings), data_key=key, retrain=RETRAIN,
        trained_on=f"{settings.scenes} simulated occlusion scenes from seed "
                   f"{settings.seed}, {len(y)} boundary pixels",
        scores=held_out_scores(model, settings))
    return model, card
