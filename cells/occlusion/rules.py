"""The rules that classify object boundary pixels in the organized frame: true contour, occluded, or missing data.

For every object pixel p with a 4-neighbour q outside the object (direction d = q − p):

* q measured: the surface beyond is compared with the object's own depth just inside the
  boundary (the median of p, p − d, p − 2d, extrapolated outward on a face slanted
  towards the camera). Nearer by more than ``jump``·z: the object continues behind it —
  **occluded**; so also when q is another object in front of it: by the medians of 3
  pixels each side (``touch``), or, where the two meet at the same depth, by the two
  pixels in contact. Otherwise, when the object itself comes back within ``reappear``
  pixels after q and goes on, q is a wrong reading in its own data (edge speckle) —
  **missing**; else (farther, or the support it stands on) the object ends — **true
  contour**.
* q missing (NaN): the missing region is grown from q along d until a measured pixel r is
  reached (at most ``max_gap`` pixels). r on the object itself and the object going on
  (missing pixels counted as its own) for ``continues`` pixels from q: a hole in its
  data — **missing** (a pixel or two of it and then its end: its lost silhouette —
  **contour**). r nearer across a wide horizontal gap (``min_missing``): a strip beside
  the nearer surface's edge that one camera sees and the other does not — its projector
  shadow (on the side away from the projector: the left in a Kinect's image) or, in a
  cloud registered to the colour camera, the strip only that camera sees (the right);
  the object goes on under it — **missing**. r nearer otherwise: the gap is the nearer
  surface's lost edge pixels — **occluded**. r farther across a wide gap on the object's
  lit side (where its own shadow cannot fall): its surface turning away from the sensor
  (grazing dropout) — **missing**. r farther or level otherwise: the object's own shadow,
  lost silhouette or a dropout on what lies behind it — **true contour**. Nothing
  reached: the missing region's cluster decides — mostly surrounded by the object (a
  hole in it): **missing**; else (out of range beyond it) **contour**.

A pixel with several outside neighbours takes the strongest class: occluded over missing
over contour (the object goes on behind at least one of them). This is the study's
proposal — work in the organized image and cluster and grow the NaN regions — because on
a mesh a true edge and an occlusion edge look the same.
"""

from __future__ import annotations

import warnings
from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy import ndimage

from cells.geometry.image import shift
from cells.occlusion.codes import (
    CONTOUR,
    DIRECTIONS,
    MISSING,
    OCCLUDED,
    PRIORITY,
    Boundaries,
)
from cells.types import Intrinsics
from graphkit import Params


def focal_length(points: np.ndarray) -> float:
    """The horizontal focal length (pixels) of an organized cloud
    (``Intrinsics.from_cloud``)."""
    return Intrinsics.from_cloud(points).fx


class BoundaryRules(Params):
    """The rules' params (the module doc says how each is used); ``ClassifyBoundaries``
    takes them as its own, so their defaults are written once, here."""

    jump: float = Field(0.01, gt=0, lt=1, description="Relative depth step that makes a "
                        "surface nearer.")
    look: int = Field(6, ge=1, le=50, description="Pixels beyond the boundary over which "
                      "another object's nearest depth counts.")
    max_gap: int = Field(30, ge=1, description="Longest walk across missing data, px.")
    min_missing: int = Field(3, ge=1, description="Narrower missing gaps are lost edge "
                             "pixels, not hidden surface, px.")
    shadow_side: Literal["left", "right"] = Field(
        "left", description="Image side of a near edge where projector shadows fall (left "
        "for a Kinect, whose projector is to the right of the camera).")
    registered: bool = Field(False, description="The depth is registered to the colour "
                             "camera (a Kinect's registered mode, the mOSD clouds): strips "
                             "beside near edges on the side away from the shadows are "
                             "unseen data too.")
    enclosed_share: float = Field(0.6, gt=0, le=1, description="A missing region whose "
                                  "rim is at least this share on the object is a hole in "
                                  "it (missing), else beyond it (contour).")
    continues: int = Field(3, ge=1, description="Pixels the object must go on beyond a "
                           "boundary to hide surface there.")
    reappear: int = Field(2, ge=0, description="Pixels after a foreign measured pixel "
                          "within which the object coming back makes that pixel a wrong "
                          "reading of it.")
    touch: float = Field(0.002, ge=0, description="Relative depth margin by which another "
                         "object right beyond the boundary (medians of 3 pixels each "
                         "side) must be nearer to occlude.")
    contact: float = Field(0.002, ge=0, description="Relative depth difference of the two "
                           "pixels in contact within which they decide instead (the "
                           "objects meet at the same depth there).")


def classify_boundaries(points: np.ndarray, objects: np.ndarray, **rules: Any) -> Boundaries:
    """Boundary classes of the objects (labels ≥ 2) of an organized cloud (H, W, 3);
    ``rules``: fields of :class:`BoundaryRules` (its defaults for the others)."""
    r = BoundaryRules(**rules)
    jump, max_gap, enclosed_share, shadow_side = r.jump, r.max_gap, r.enclosed_share, \
        r.shadow_side
    look, min_missing, continues, reappear = r.look, r.min_missing, r.continues, r.reappear
    touch, contact, registered = r.touch, r.contact, r.registered
    toward_shadow_edge = 1 if shadow_side == "left" else -1  # walking +x from the shadow
    z = points[..., 2].astype(np.float32)
    valid = np.isfinite(z)
    obj = np.asarray(objects).astype(np.int64)
    h, w = obj.shape
    classes = np.zeros((h, w), np.uint8)
    inside = (obj >= 2) & valid
    missing_regions, _ = ndimage.label(~valid)
    colour_strips = np.zeros((h, w), bool) if registered else None
    for dy, dx in DIRECTIONS:
        q_obj = shift(obj, dy, dx, -1)
        q_valid = shift(valid, dy, dx, False)
        on_edge = inside & (q_obj != obj)
        ys, xs = np.nonzero(on_edge)
        if not len(ys):
            continue
        lab, zp = obj[ys, xs], z[ys, xs]
        # the object's depth just inside: median of p, p - d, p - 2d where on the object
        stack = [zp]
        for k in (1, 2):
            yy, xx = np.clip(ys - k * dy, 0, h - 1), np.clip(xs - k * dx, 0, w - 1)
            zk = z[yy, xx]
            stack.append(np.where((obj[yy, xx] == lab) & valid[yy, xx], zk, np.nan))
        z_in = _nanmedian(np.stack(stack))
        # the object's own depth change per pixel outward where it comes towards the
        # camera (a slanted face): the surface beyond is compared with it extrapolated
        slope = np.where(np.isfinite(stack[2]), (stack[0] - stack[2]) / 2,
                         np.where(np.isfinite(stack[1]), stack[0] - stack[1], 0))
        slope = np.minimum(slope, 0)
        cls = np.full(len(ys), CONTOUR, np.uint8)
        qv = q_valid[ys, xs]
        qy, qx = ys + dy, xs + dx
        # the surface beyond: its nearest depth over ``look`` pixels, on whatever lies there
        # (a touching occluder meets the object at equal depth and comes nearer after)
        q_lab = obj[np.clip(qy, 0, h - 1), np.clip(qx, 0, w - 1)]
        z_out = np.full(len(ys), np.inf, np.float32)
        for k in range(1, look + 1):
            yy, xx = ys + k * dy, xs + k * dx
            ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
            yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
            same_surface = ok & valid[yy, xx] & (obj[yy, xx] == q_lab) & (q_lab >= 2)
            if k == 1:
                same_surface = ok & valid[yy, xx]
            z_out = np.where(same_surface, np.fmin(z_out, z[yy, xx] - slope * k), z_out)
        # another object right beyond: which of the two is in front decides, by the
        # medians of a few pixels on either side (touching objects differ by millimetres)
        other = np.full((3, len(ys)), np.nan, np.float32)
        for k in range(1, 4):
            yy, xx = np.clip(ys + k * dy, 0, h - 1), np.clip(xs + k * dx, 0, w - 1)
            on_other = (obj[yy, xx] == q_lab) & valid[yy, xx]
            other[k - 1] = np.where(on_other, z[yy, xx], np.nan)
        z_other = _nanmedian(other)
        # where the two meet at (nearly) the same depth, the two pixels in contact
        z_q = z[np.clip(qy, 0, h - 1), np.clip(qx, 0, w - 1)]
        with np.errstate(invalid="ignore"):
            in_front = np.where(np.abs(z_q - zp) > contact * zp, z_other < z_in * (1 - touch),
                                z_q < zp)
            occluded = qv & ((z_out < z_in * (1 - jump)) | ((q_lab >= 2) & in_front))
        cls[occluded] = OCCLUDED
        # a measured pixel that is not the object, with the object going on right after
        # it: the object's own data is wrong there (edge speckle) — **missing**
        back = np.zeros(len(ys), bool)
        for k in range(2, reappear + 2):
            yy, xx = ys + k * dy, xs + k * dx
            ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
            yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
            at = ok & (obj[yy, xx] == lab) & valid[yy, xx]
            back |= at & (k + _object_run(obj, valid, ys + k * dy, xs + k * dx, lab, dy, dx,
                                          continues) >= continues)
        cls[qv & ~occluded & back] = MISSING
        # across missing data: grow the NaN region along d to the first measured pixel
        todo = np.flatnonzero(~qv & (qy >= 0) & (qy < h) & (qx >= 0) & (qx < w))
        result = np.full(len(todo), -1, np.int8)  # -1 unresolved
        ran_off = np.zeros(len(todo), bool)
        for k in range(1, max_gap + 1):
            open_ = (result < 0) & ~ran_off
            if not open_.any():
                break
            ry, rx = ys[todo] + k * dy, xs[todo] + k * dx
            outside = (ry < 0) | (ry >= h) | (rx < 0) | (rx >= w)
            ran_off |= open_ & outside  # the region decides, as for a long walk
            ryc, rxc = np.clip(ry, 0, h - 1), np.clip(rx, 0, w - 1)
            hit = open_ & ~outside & valid[ryc, rxc]
            if hit.any():
                zr = z[ryc[hit], rxc[hit]]
                same = obj[ryc[hit], rxc[hit]] == lab[todo[hit]]
                # the object beyond the gap must go on far enough to be hidden surface:
                # a pixel or two of it and then its end is its lost silhouette
                run = np.where(same, _object_run(obj, valid, ry[hit], rx[hit],
                                                 lab[todo[hit]], dy, dx, continues - 1), 0)
                same_hidden = same & (k + run >= continues)  # gap (k − 1), r, run
                ref = z_in[todo[hit]]
                nearer = zr < ref * (1 - jump)
                gap = k - 1
                wide = np.full(len(zr), gap >= min_missing)
                # beside a nearer surface's edge, a wide gap is its projector shadow (on
                # the shadow side) or, in a cloud registered to the colour camera, the
                # strip that camera sees and the depth camera did not (the other side):
                # the object goes on under it
                under_shadow = nearer & wide & (dy == 0) & ((dx == toward_shadow_edge) |
                                                            registered)
                # a wide gap on the object's lit side before a farther surface is its
                # own surface turning away (grazing dropout): its shadow falls the other way
                lit_side = ~nearer & wide & (dy == 0) & (dx == toward_shadow_edge)
                result[hit] = np.select([same_hidden, same, under_shadow, nearer, lit_side],
                                        [MISSING, CONTOUR, MISSING, OCCLUDED, MISSING], CONTOUR)
                if registered and dx == -toward_shadow_edge:
                    strip = under_shadow & ~same
                    colour_strips[ys[todo[hit]][strip], xs[todo[hit]][strip]] = True
        left = result < 0
        if left.any():  # the missing region's cluster decides
            idx = todo[left]
            regions = missing_regions[qy[idx], qx[idx]]
            result[left] = [_region_class(missing_regions, r, obj, int(o), enclosed_share)
                            for r, o in zip(regions, lab[idx])]
        cls[todo] = result
        current = classes[ys, xs]
        classes[ys, xs] = np.where(PRIORITY[cls] > PRIORITY[current], cls, current)
    return Boundaries(classes, np.where(classes > 0, obj, 0), colour_strips)


def _object_run(obj: np.ndarray, valid: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                lab: np.ndarray, dy: int, dx: int, n: int) -> np.ndarray:
    """How many of the n pixels after (ys, xs) along (dy, dx) go on being object ``lab``
    without a break; missing pixels count as the object (its data lost there)."""
    run = np.zeros(len(ys), np.int64)
    going = np.ones(len(ys), bool)
    h, w = obj.shape
    for m in range(1, n + 1):
        ty, tx = ys + m * dy, xs + m * dx
        inside_img = (ty >= 0) & (ty < h) & (tx >= 0) & (tx < w)
        ty, tx = np.clip(ty, 0, h - 1), np.clip(tx, 0, w - 1)
        here = (obj[ty, tx] == lab) | ~valid[ty, tx]
        going &= inside_img & here
        run += going
    return run


def _nanmedian(stack: np.ndarray) -> np.ndarray:
    """Median over axis 0 ignoring NaN; NaN where a column has no value (quietly)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(stack, axis=0)


def _region_class(regions: np.ndarray, region: int, obj: np.ndarray, label: int,
                  enclosed_share: float) -> int:
    """MISSING when the missing-data region is mostly surrounded by the object (a hole in
    it); else CONTOUR (beyond the object: out of range, or what lies behind it)."""
    mask = regions == region
    rim = ndimage.binary_dilation(mask) & ~mask
    return MISSING if (obj[rim] == label).mean() >= enclosed_share else CONTOUR
