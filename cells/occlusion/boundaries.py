"""Object boundary pixels in the organized frame: true contour, occluded, or missing data.

For every object pixel p with a 4-neighbour q outside the object (direction d = q − p):

* q measured: the surface beyond is compared with the object's own depth just inside the
  boundary (the median of p, p − d, p − 2d). Nearer by more than ``jump``·z: the object
  continues behind it — **occluded**; so also when q is another object whose depth just
  beyond (the median of 3 pixels) is nearer at all (``touch``: touching objects differ by
  millimetres). Otherwise, when the object itself comes back within
  ``reappear`` pixels after q, q is a wrong reading in its own data (edge speckle) —
  **missing**; else (farther, or the support it stands on) the object ends — **true
  contour**.
* q missing (NaN): the missing region is grown from q along d until a measured pixel r is
  reached (at most ``max_gap`` pixels). r on the object itself and the object going on
  for ``continues`` pixels from q: a hole in its data — **missing** (a pixel or two of it
  and then its end: its lost silhouette — **contour**). r nearer, and the object on the
  shadow side of it (projector shadows fall on the far surface beside a near surface's
  edge on the side away from the projector: the left in a Kinect's image): the region is
  that surface's shadow falling on the object, which goes on under it — **missing**. r
  nearer on any other side: the gap is the nearer surface's lost edge pixels —
  **occluded**. r farther or level: the object's own shadow, lost silhouette or a dropout
  on what lies behind it — **true contour**. Nothing reached: the missing region's
  cluster decides — mostly surrounded by the object, or at the image border: **missing**.

A pixel with several outside neighbours takes the strongest class: occluded over missing
over contour (the object goes on behind at least one of them). This is the study's
proposal — work in the organized image and cluster and grow the NaN regions — because on
a mesh a true edge and an occlusion edge look the same.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy import ndimage

from cells.types import Intrinsics, PointCloud
from graphkit import Cell, Input, Output, Params

NONE, CONTOUR, OCCLUDED, MISSING = 0, 1, 2, 3
CLASS_NAMES = {CONTOUR: "contour", OCCLUDED: "occluded", MISSING: "missing"}
PRIORITY = np.array([0, 1, 3, 2])  # NONE < CONTOUR < MISSING < OCCLUDED
DIRECTIONS = ((0, 1), (0, -1), (1, 0), (-1, 0))


@dataclass(eq=False)
class Boundaries:
    """Classified object boundaries of one organized frame.

    classes : uint8 (H, W): 0 not a boundary, 1 contour, 2 occluded, 3 missing.
    objects : the object labels (H, W) the boundaries belong to (≥ 2 objects).
    """

    classes: np.ndarray
    objects: np.ndarray

    def summary(self) -> list[dict[str, Any]]:
        """Per object: label and the pixel count of each class."""
        out = []
        for label in np.unique(self.objects[self.classes > 0]):
            c = self.classes[self.objects == label]
            out.append({"label": int(label), **{name: int((c == k).sum())
                                                for k, name in CLASS_NAMES.items()}})
        return out

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import image_preview
        return {"title": "boundaries: 1 contour, 2 occluded, 3 missing",
                **image_preview(self.classes.astype(np.uint32), "labels")}


def shift(a: np.ndarray, dy: int, dx: int, fill: Any) -> np.ndarray:
    """b[y, x] = a[y + dy, x + dx] (``fill`` outside the image)."""
    out = np.full_like(a, fill)
    h, w = a.shape
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy),
                                                                 slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx),
                                                                 slice(-dx, w))
    out[yd, xd] = a[ys, xs]
    return out


def focal_length(points: np.ndarray) -> float:
    """The horizontal focal length (pixels) of an organized cloud
    (``Intrinsics.from_cloud``)."""
    return Intrinsics.from_cloud(points).fx


def classify_boundaries(points: np.ndarray, objects: np.ndarray, jump: float = 0.01,
                        max_gap: int = 30, enclosed_share: float = 0.6,
                        shadow_side: str = "left", look: int = 6, min_missing: int = 3,
                        continues: int = 3, reappear: int = 2, touch: float = 0.002
                        ) -> Boundaries:
    """Boundary classes of the objects (labels ≥ 2) of an organized cloud (H, W, 3).

    min_missing : a missing gap at least this wide can hide part of the object (narrower:
    lost edge pixels). continues : pixels
    the object must go on beyond a boundary to hide surface there. reappear : pixels after
    a foreign measured pixel within which the object coming back makes that pixel a wrong
    reading of it. touch : relative depth margin by which another object right beyond the
    boundary (medians of 3 pixels each side) must be nearer to occlude.
    jump : relative depth step that makes a surface nearer. look : pixels beyond the
    boundary over which another object's nearest depth counts. max_gap : longest walk across
    missing data, pixels. shadow_side : where projector shadows fall beside a near edge in
    the image ("left" for a Kinect, whose projector is to the right of the camera)."""
    toward_shadow_edge = 1 if shadow_side == "left" else -1  # walking +x from the shadow
    z = points[..., 2].astype(np.float32)
    valid = np.isfinite(z)
    obj = np.asarray(objects).astype(np.int64)
    h, w = obj.shape
    classes = np.zeros((h, w), np.uint8)
    inside = (obj >= 2) & valid
    missing_regions, _ = ndimage.label(~valid)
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
            z_out = np.where(same_surface, np.fmin(z_out, z[yy, xx]), z_out)
        # another object right beyond: which of the two is in front decides, by the
        # medians of a few pixels on either side (touching objects differ by millimetres)
        other = np.full((3, len(ys)), np.nan, np.float32)
        for k in range(1, 4):
            yy, xx = np.clip(ys + k * dy, 0, h - 1), np.clip(xs + k * dx, 0, w - 1)
            on_other = (obj[yy, xx] == q_lab) & valid[yy, xx]
            other[k - 1] = np.where(on_other, z[yy, xx], np.nan)
        z_other = _nanmedian(other)
        with np.errstate(invalid="ignore"):
            occluded = qv & ((z_out < z_in * (1 - jump)) |
                             ((q_lab >= 2) & (z_other < z_in * (1 - touch))))
        cls[occluded] = OCCLUDED
        # a measured pixel that is not the object, with the object going on right after
        # it: the object's own data is wrong there (edge speckle) — **missing**
        back = np.zeros(len(ys), bool)
        for k in range(2, reappear + 2):
            yy, xx = ys + k * dy, xs + k * dx
            ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
            yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
            back |= ok & (obj[yy, xx] == lab) & valid[yy, xx]
        cls[qv & ~occluded & back] = MISSING
        # across missing data: grow the NaN region along d to the first measured pixel
        todo = np.flatnonzero(~qv & (qy >= 0) & (qy < h) & (qx >= 0) & (qx < w))
        result = np.full(len(todo), -1, np.int8)  # -1 unresolved
        for k in range(1, max_gap + 1):
            open_ = result < 0
            if not open_.any():
                break
            ry, rx = ys[todo] + k * dy, xs[todo] + k * dx
            outside = (ry < 0) | (ry >= h) | (rx < 0) | (rx >= w)
            result[open_ & outside] = MISSING  # ran off the image
            ryc, rxc = np.clip(ry, 0, h - 1), np.clip(rx, 0, w - 1)
            hit = open_ & ~outside & valid[ryc, rxc]
            if hit.any():
                zr = z[ryc[hit], rxc[hit]]
                same = obj[ryc[hit], rxc[hit]] == lab[todo[hit]]
                # the object beyond the gap must go on far enough to be hidden surface:
                # a pixel or two of it and then its end is its lost silhouette
                run = np.zeros(len(zr), np.int64)
                going = same.copy()
                for m in range(1, continues):
                    ty, tx = ry[hit] + m * dy, rx[hit] + m * dx
                    inside_img = (ty >= 0) & (ty < h) & (tx >= 0) & (tx < w)
                    ty, tx = np.clip(ty, 0, h - 1), np.clip(tx, 0, w - 1)
                    going &= inside_img & (obj[ty, tx] == lab[todo[hit]])
                    run += going
                same_hidden = same & (k + run >= continues)  # gap (k − 1), r, run
                ref = z_in[todo[hit]]
                nearer = zr < ref * (1 - jump)
                gap = k - 1
                wide = np.full(len(zr), gap >= min_missing)
                # a nearer surface's shadow falls on the object (it goes on under it)
                under_shadow = nearer & wide & (dy == 0) & (dx == toward_shadow_edge)
                result[hit] = np.select([same_hidden, same, under_shadow, nearer],
                                        [MISSING, CONTOUR, MISSING, OCCLUDED], CONTOUR)
        left = result < 0
        if left.any():  # the missing region's cluster decides
            idx = todo[left]
            regions = missing_regions[qy[idx], qx[idx]]
            result[left] = [_region_class(missing_regions, r, obj, int(o), enclosed_share)
                            for r, o in zip(regions, lab[idx])]
        cls[todo] = result
        current = classes[ys, xs]
        classes[ys, xs] = np.where(PRIORITY[cls] > PRIORITY[current], cls, current)
    return Boundaries(classes, np.where(classes > 0, obj, 0))


def _nanmedian(stack: np.ndarray) -> np.ndarray:
    """Median over axis 0 ignoring NaN; NaN where a column has no value (quietly)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(stack, axis=0)


def _region_class(regions: np.ndarray, region: int, obj: np.ndarray, label: int,
                  enclosed_share: float) -> int:
    """MISSING when the missing-data region is mostly surrounded by the object or touches
    the image border; else CONTOUR."""
    mask = regions == region
    if mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any():
        return MISSING
    rim = ndimage.binary_dilation(mask) & ~mask
    return MISSING if (obj[rim] == label).mean() >= enclosed_share else CONTOUR


class ClassifyBoundaries(Cell):
    """Each object's boundary pixels as true contour, occluded or missing data, in the
    organized frame (see the module doc)."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), camera frame, metres"),
              Input("labels", np.ndarray, "(H, W) 0 none, 1 support, 2.. objects"))
    outputs = (Output("boundaries", Boundaries, "class image (0 none, 1 contour, "
                      "2 occluded, 3 missing) and the objects they belong to"),
               Output("summary", list, "per object: label and pixels of each class"))

    class Params(Params):
        jump: float = Field(0.01, gt=0, lt=1, description="Relative depth step that makes "
                            "a surface nearer.")
        look: int = Field(6, ge=1, le=50, description="Pixels beyond the boundary over "
                          "which another object's nearest depth counts.")
        max_gap: int = Field(30, ge=1, description="Longest walk across missing data, px.")
        min_missing: int = Field(3, ge=1, description="Narrower missing gaps are lost "
                                 "edge pixels, not hidden surface, px.")
        shadow_side: Literal["left", "right"] = Field(
            "left", description="Image side of a near edge where projector shadows fall "
            "(left for a Kinect).")

    def process(self, cloud: PointCloud, labels: np.ndarray) -> dict[str, Any]:
        if not cloud.organized or labels.shape != cloud.shape:
            self.warn(f"needs an organized cloud and labels of its shape; got "
                      f"{cloud.shape} and {labels.shape}: no boundaries")
            shape = labels.shape if labels.ndim == 2 else (0, 0)
            empty = Boundaries(np.zeros(shape, np.uint8), np.zeros(shape, np.int64))
            return {"boundaries": empty, "summary": []}
        p = self.params
        b = classify_boundaries(cloud.points, labels, p.jump, p.max_gap,
                                shadow_side=p.shadow_side, look=p.look,
                                min_missing=p.min_missing)
        return {"boundaries": b, "summary": b.summary()}
