"""A learned boundary classifier: gradient-boosted trees on the local pattern around each
object boundary pixel, trained on simulated occlusion scenes against their noise-free
truth (``cells/occlusion/truth.py``).

The hand-written rules (``boundaries.py``) read one line of pixels out of the object; the
noise of a Kinect's silhouettes (lateral noise, dropout, mixed pixels) makes one line a
weak witness of whether the object really goes on three pixels or ends. The trees see the
same evidence on the two neighbouring lines too, with depths, the object's own depth
inside, and the rules' own class, in all four directions (the image sides differ: shadows
fall on the left). They are trained on scenes of the simulator (``cells/occlusion/training.py``, seeds
disjoint from the ones ``tools/eval_occlusion.py`` scores), half of them registered to the
colour camera, and shipped as a file of the package (``cells/artifacts.py``); nothing
trains at run time. scikit-learn's
``HistGradientBoostingClassifier`` (Ke et al. 2017, LightGBM's histogram boosting).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cells import artifacts
from cells.geometry.image import shift
from cells.occlusion.codes import DIRECTIONS, MISSING, OCCLUDED, Boundaries
from cells.occlusion.rules import classify_boundaries

LINE = 8  # pixels read along the direction out of the object
SIDE_LINE = 5  # pixels read on each neighbouring line
INSIDE = 3  # pixels of the object's own depth read inwards
# codes of a pixel beyond the boundary
OBJECT, NAN, OTHER, SUPPORT, OFF_IMAGE = 0, 1, 2, 3, 4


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


NAME = "boundary-classifier"


def load_model() -> Any:
    """The shipped classifier (``cells/trained/boundary-classifier.skops``), read once per
    process; ``tools/train_models.py boundary-classifier`` makes it
    (``cells/occlusion/training.py``)."""
    return artifacts.load(NAME)[0]
