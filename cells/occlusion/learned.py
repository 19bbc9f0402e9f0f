"""A learned boundary classifier: gradient-boosted trees on the local pattern around each
object boundary pixel, trained on simulated occlusion scenes against their noise-free
truth (``cells/occlusion/truth.py``).

The hand-written rules (``boundaries.py``) read one line of pixels out of the object; the
noise of a Kinect's silhouettes (lateral noise, dropout, mixed pixels) makes one line a
weak witness of whether the object really goes on three pixels or ends. The trees see the
same evidence on the two neighbouring lines too, with depths, the object's own depth
inside, and the rules' own class, in all four directions (the image sides differ: shadows
fall on the left). They are trained once on scenes of the simulator (seeds from 10 000,
disjoint from the ones ``tools/eval_occlusion.py`` scores), half of them registered to the
colour camera, and cached under ``$GRAPHKIT_CACHE`` (default ``~/.cache/graphkit``) by a
key over the training settings and the source of every module that shapes the data, so a
change to the simulator or the features retrains. scikit-learn's
``HistGradientBoostingClassifier`` (Ke et al. 2017, LightGBM's histogram boosting).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cells import model_cache as cached
from cells.occlusion.boundaries import (
    DIRECTIONS,
    MISSING,
    OCCLUDED,
    Boundaries,
    classify_boundaries,
    shift,
)

TRAIN_SEED = 10_000
LINE = 8  # pixels read along the direction out of the object
SIDE_LINE = 5  # pixels read on each neighbouring line
INSIDE = 3  # pixels of the object's own depth read inwards
# codes of a pixel beyond the boundary
OBJECT, NAN, OTHER, SUPPORT, OFF_IMAGE = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class TrainingSettings:
    """What the classifier is trained on and how (part of the cache key)."""

    scenes: int = 200
    seed: int = TRAIN_SEED
    registered_every: int = 2  # every n-th scene registered to the colour camera
    # colour camera offsets cycled over the registered scenes (m): wider ones give the
    # wide strips that nearer and farther objects far apart leave
    colour_offsets: tuple[float, ...] = (0.025, 0.05, 0.075)
    iterations: int = 200
    leaves: int = 31
    learning_rate: float = 0.1


def boundary_features(points: np.ndarray, objects: np.ndarray, rules: np.ndarray,
                      registered: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features (N, F) float32 of the N boundary pixels the rules found (``rules`` > 0),
    and their rows and columns.

    Per direction: the code (object, missing, other object, support, off the image) of
    LINE pixels out along it and SIDE_LINE on each neighbouring line, the relative depth
    (z − z_p)/z_p of the LINE pixels and of INSIDE pixels of the object inwards; then
    the rules' class, the depth z_p (m) and ``registered``. NaN where there is no depth.
    """
    z = points[..., 2].astype(np.float32)
    valid = np.isfinite(z)
    obj = np.asarray(objects).astype(np.int64)
    h, w = obj.shape
    ys, xs = np.nonzero(rules > 0)
    me, zp = obj[ys, xs], z[ys, xs]
    columns = [rules[ys, xs].astype(np.float32)]
    for dy, dx in DIRECTIONS:
        for off in (-1, 0, 1):
            oy, ox = off * dx, off * dy  # across the direction
            for k in range(1, (LINE if off == 0 else SIDE_LINE) + 1):
                yy, xx = ys + oy + k * dy, xs + ox + k * dx
                ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
                yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
                lab, v = obj[yy, xx], valid[yy, xx]
                columns.append(np.select(
                    [~ok, ~v, lab == me, lab >= 2], [OFF_IMAGE, NAN, OBJECT, OTHER],
                    SUPPORT).astype(np.float32))
                if off == 0:
                    columns.append(np.where(ok & v, (z[yy, xx] - zp) / zp, np.nan))
        for k in range(1, INSIDE + 1):
            yy, xx = np.clip(ys - k * dy, 0, h - 1), np.clip(xs - k * dx, 0, w - 1)
            own = valid[yy, xx] & (obj[yy, xx] == me)
            columns.append(np.where(own, (z[yy, xx] - zp) / zp, np.nan))
    columns += [zp, np.full(len(ys), float(registered), np.float32)]
    return np.stack(columns, 1).astype(np.float32), ys, xs


def classify_learned(points: np.ndarray, objects: np.ndarray, model: Any,
                     registered: bool = False, evidence: bool = True,
                     **rules: Any) -> Boundaries:
    """Boundary classes of the objects (labels ≥ 2) of an organized cloud (H, W, 3): the
    rules find the boundary pixels (``rules`` are their keyword arguments) and the trained
    ``model`` (``load_model``) decides each one's class.

    With ``evidence`` (the default), an *occluded* verdict of the trees must also stand on
    the measured data, where the simulator they learned from differs from a real Kinect:

    * in a registered cloud, a pixel bordering a strip that only the colour camera sees
      (``Boundaries.colour_strips``) stays *missing*, as the rules find: the far object goes
      on under the strip. The simulator's strips are about a pixel wider than a real
      Kinect's beside the same depth step, so the trees never saw strips this narrow;
    * at a contact with another object (every outside neighbour measured), with no
      neighbour measured nearer and no surface nearer by ``jump``·z within ``look`` pixels
      (``unevidenced_contacts``), the rules decide: the trees learned the noise-free
      truth, where a face slanting on across the contact is nearer by a fraction of a
      millimetre, which a Kinect's depth steps cannot show.
    """
    found = classify_boundaries(points, objects, registered=registered, **rules)
    x, ys, xs = boundary_features(points, objects, found.classes, registered)
    classes = np.zeros_like(found.classes)
    if len(ys):
        classes[ys, xs] = model.predict(x).astype(np.uint8)
    if evidence:
        if found.colour_strips is not None:
            classes[found.colour_strips & (classes == OCCLUDED)] = MISSING
        weak = (classes == OCCLUDED) & unevidenced_contacts(
            points, objects, rules.get("look", 6), rules.get("jump", 0.01))
        classes[weak] = found.classes[weak]
    obj = np.asarray(objects).astype(np.int64)
    return Boundaries(classes, np.where(classes > 0, obj, 0), found.colour_strips)


def unevidenced_contacts(points: np.ndarray, objects: np.ndarray, look: int = 6,
                         jump: float = 0.01) -> np.ndarray:
    """bool (H, W): object pixels (labels ≥ 2) that touch another object where nothing
    measured shows it in front: every 4-neighbour outside the object is measured, at least
    one is another object, none of those is nearer (measured depth), and along no direction
    out of the object does a surface within ``look`` pixels come nearer than (1 − ``jump``)
    times the pixel's depth."""
    z = points[..., 2].astype(np.float32)
    valid = np.isfinite(z)
    obj = np.asarray(objects).astype(np.int64)
    inside = (obj >= 2) & valid
    touches = np.zeros(obj.shape, bool)
    evidence = np.zeros(obj.shape, bool)
    far = np.where(valid, z, np.inf)
    for dy, dx in DIRECTIONS:
        q_obj, q_valid = shift(obj, dy, dx, -1), shift(valid, dy, dx, False)
        edge = inside & (q_obj != obj)
        other = edge & q_valid & (q_obj >= 2)
        touches |= other
        nearest = np.full(obj.shape, np.inf, np.float32)
        for k in range(1, look + 1):
            nearest = np.minimum(nearest, shift(far, k * dy, k * dx, np.inf))
        with np.errstate(invalid="ignore"):
            evidence |= edge & (~q_valid | (other & (shift(z, dy, dx, np.nan) < z)) |
                                (nearest < z * (1 - jump)))
    return touches & ~evidence


def training_data(settings: TrainingSettings) -> tuple[np.ndarray, np.ndarray]:
    """Features and true classes of the boundary pixels of ``settings.scenes`` simulated
    occlusion scenes (image border left out)."""
    from cells.occlusion.truth import border_mask, true_classes
    from cells.sim.families import make_scene
    from cells.sim.kinect_model import KinectNoise
    from cells.sim.render import SceneRenderer
    xs_, ys_ = [], []
    for k in range(settings.scenes):
        seed = settings.seed + k
        registered = k % settings.registered_every == settings.registered_every - 1
        offsets = settings.colour_offsets
        noise = KinectNoise(registered=registered,
                            colour_offset=offsets[(k // settings.registered_every) %
                                                  len(offsets)])
        renderer = SceneRenderer(make_scene("occlusion", seed))
        frame, gt = renderer.render(noise, np.random.default_rng([seed, 0]))
        view = renderer.colour_view(noise.colour_offset) if registered else renderer
        ideal = view.ideal()
        points = frame.to_cloud().points
        rules = classify_boundaries(points, gt.labels, registered=registered).classes
        x, rows, cols = boundary_features(points, gt.labels, rules, registered)
        truth = true_classes(gt.labels, ideal["labels"], ideal["depth"])
        keep = ((truth > 0) & ~border_mask(truth.shape))[rows, cols]
        truth = truth[rows, cols]
        xs_.append(x[keep])
        ys_.append(truth[keep])
    return np.concatenate(xs_), np.concatenate(ys_)


def train(settings: TrainingSettings = TrainingSettings()) -> Any:
    """Fit the classifier on freshly rendered training scenes (about a minute)."""
    x, y = training_data(settings)
    return cached.fit_trees(x, y, settings.iterations, settings.leaves,
                            settings.learning_rate)


_SOURCES = ("model_cache.py", "occlusion/boundaries.py", "occlusion/learned.py",
            "occlusion/truth.py", "sim/kinect_model.py", "sim/render.py", "sim/families.py",
            "sim/scene.py", "sim/meshes.py")


def model_key(settings: TrainingSettings = TrainingSettings()) -> str:
    """Hash of the training settings, the scikit-learn version and the source of the
    modules that shape the training data and features."""
    return cached.model_key(sorted(asdict(settings).items()), _SOURCES)


def load_model(settings: TrainingSettings = TrainingSettings(), quiet: bool = False) -> Any:
    """The trained classifier: from this process, else the cache, else trained now (and
    cached; a note goes to stderr as it takes about a minute)."""
    return cached.cached_model(
        "boundary-classifier", model_key(settings), lambda: train(settings),
        f"training the boundary classifier on {settings.scenes} simulated scenes", quiet)
