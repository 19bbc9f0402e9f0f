"""Organized segmentation of objects on a support plane: the pixel grid does the clustering.

Objects are the points above the support plane and inside its hull. They are split where
the surface is broken: at depth discontinuities (occlusion boundaries) and at *concave
creases*, where two surfaces meet in a valley — two boxes side by side, a box on a box, a
cap on a bottle. Convex edges (the edges of one box) keep a surface together. The signed
curvature across a crease is measured from the normal field: for neighbours a and b,
κ = (n_a − n_b)·(p_a − p_b) / |p_a − p_b|², negative in a valley (Stein et al., "Object
Partitioning using Local Convexity", CVPR 2014, use the same sign test between supervoxels;
here it runs per pixel on the image grid). The remaining pixels are labelled as 4-connected
components (scipy.ndimage.label) and the cut pixels are given back to the nearest segment
on their own surface.
"""

from __future__ import annotations

import numpy as np
import scipy  # scipy.ndimage loads on first use, not at graph load

FRINGE_CONTACT = 0.6
"""A fringe joins its segment when at least this × √(its size) of its pixels touch it."""
SIZE_STEPS = 4
"""Pixels of regrowth after which a segment's size is judged (see ``label_segments``)."""
REST_FLOOR = 1.5
"""A region of cut pixels alone (no uncut core) is an object when this × the smallest:
flying pixels at an edge that no segment reaches are not one."""


def depth_breaks(points: np.ndarray, jump: float | np.ndarray, slope_ratio: float = 0.0
                 ) -> np.ndarray:
    """bool (H, W): pixels beside a depth step larger than ``jump``·z (``jump`` relative,
    one number or per pixel (H, W), see ``depth_jump_map``).

    With ``slope_ratio`` > 0, a step is a break only when it is also that many times the
    smaller of the steps just before and after it along the same row or column: a
    surface seen at a steep angle changes depth fast but evenly (a cylinder's flank far
    away), an occluding edge changes it once. NaN neighbours are not breaks (they are no
    candidates anyway)."""
    z = points[..., 2]
    zf = np.where(np.isfinite(z), z, np.nan)
    reach = zf * jump  # the largest step on one surface, metres, per pixel
    out = np.zeros(z.shape, bool)
    for zz, rr, o in ((zf, reach, out), (zf.T, reach.T, out.T)):  # rows, then columns
        d = np.abs(zz[:, 1:] - zz[:, :-1])
        with np.errstate(invalid="ignore"):
            step = d > np.fmin(rr[:, 1:], rr[:, :-1])
            if slope_ratio > 0:
                calm = np.full(d.shape, np.nan, d.dtype)
                calm[:, 1:] = d[:, :-1]  # the step before
                calm[:, :-1] = np.fmin(calm[:, :-1], d[:, 1:])  # and the one after
                step &= ~(d <= slope_ratio * calm)
        o[:, 1:] |= step
        o[:, :-1] |= step
    return out


def concave_creases(points: np.ndarray, normals: np.ndarray, step: int,
                    curvature: float) -> np.ndarray:
    """bool (H, W): pixels where the surface folds into a valley sharper than
    ``curvature`` (1/m) along rows or columns, measured ``step`` pixels apart."""
    out = np.zeros(points.shape[:2], bool)
    s = step
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(2 * s, None), slice(None, -2 * s)
        pa, pb, na, nb = points[tuple(a)], points[tuple(b)], normals[tuple(a)], normals[tuple(b)]
        num = np.zeros(pa.shape[:2], np.float32)
        den = np.zeros(pa.shape[:2], np.float32)
        for c in range(3):
            dp = pa[..., c] - pb[..., c]
            num += (na[..., c] - nb[..., c]) * dp
            den += dp * dp
        with np.errstate(invalid="ignore", divide="ignore"):
            k = num / den
        mid = [slice(None)] * 2
        mid[axis] = slice(s, -s)
        with np.errstate(invalid="ignore"):
            out[tuple(mid)] |= k < -curvature
    return out


def depth_jump_map(z: np.ndarray, jump: float, at_depth: float, most: float = 0.0
                   ) -> float | np.ndarray:
    """The relative depth step that separates surfaces, per pixel: ``jump`` at
    ``at_depth`` metres; nearer, the same step in metres (``jump`` × ``at_depth``: the
    Kinect's depth noise has a floor, 1.2 mm at any range, Nguyen et al., 3DIMPVT 2012,
    and a face seen at a steep angle near the sensor changes depth by millimetres a
    pixel, unevenly where a pixel reports its neighbour's depth — a step shrinking with
    z cuts surfaces at 0.5 m into specks); growing in proportion to depth beyond (a step
    ∝ z², as the noise and quantization grow: Khoshelham & Elberink, Sensors 2012), up
    to ``most`` (relative; 0: no bound) — far away the gap between two objects standing
    one behind the other does not grow with z², and an unbounded step merges them;
    ``at_depth`` 0: ``jump`` everywhere."""
    if at_depth <= 0:
        return jump
    with np.errstate(invalid="ignore"):
        zz = np.where(np.isfinite(z) & (z > 0), z, at_depth).astype(np.float32)
        out = (jump / at_depth) * np.maximum(zz, at_depth) ** 2 / zz
    return np.minimum(out, np.float32(most)) if most > 0 else out


def size_floors(labels: np.ndarray, n: int, z: np.ndarray, min_size: int,
                size_depth: float) -> np.ndarray:
    """(n + 1,) the smallest size (pixels) of each segment 1..n of ``labels``:
    ``min_size``, or with ``size_depth`` > 0, ``min_size`` × (``size_depth`` / z)² beyond
    ``size_depth`` metres (z the segment's median depth; never under 4 px): the same
    area on the object, as an object's image shrinks with the square of its distance."""
    floors = np.full(n + 1, float(min_size))
    if size_depth <= 0 or n == 0:
        return floors
    inside = (labels > 0) & np.isfinite(z)
    if not inside.any():  # no segment has a measured depth
        return floors
    depth = scipy.ndimage.median(z[inside], labels[inside], np.arange(1, n + 1))
    depth = np.nan_to_num(np.asarray(depth, np.float64), nan=size_depth)
    floors[1:] = np.maximum(4.0, min_size * (size_depth / np.maximum(depth, size_depth)) ** 2)
    return floors


def label_segments(mask: np.ndarray, cut: np.ndarray, points: np.ndarray, min_size: int,
                   regrow: int, jump: float | np.ndarray, size_depth: float = 0.0
                   ) -> np.ndarray:
    """Connected components of ``mask & ~cut``; cut pixels of ``mask`` join the nearest
    segment within ``regrow`` px when their depth agrees; segments under ``min_size``
    pixels (judged after ``SIZE_STEPS`` px of regrowth) are dropped (under
    ``size_floors`` with ``size_depth``: smaller far away); candidates no segment
    reaches become one of their own at ``REST_FLOOR`` × that size, or join a segment
    they border at its depth. Returns (H, W) int32 labels 1..K, largest first."""
    core = mask & ~cut
    z = points[..., 2]
    labels, n = scipy.ndimage.label(core)
    if n == 0:
        return labels.astype(np.int32)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = sizes >= np.maximum(1, size_floors(labels, n, z, min_size, size_depth) // 2)
    keep[0] = False
    labels[~keep[labels]] = 0
    # A segment's size is judged once it has its first SIZE_STEPS px of cut border back;
    # growing on until nothing changes then gives each cut pixel to the nearest segment
    # on its surface (a band of cut pixels between two objects is shared between them,
    # not given whole to one).
    labels = regrow_labels(labels, mask, z, min(regrow, SIZE_STEPS), jump)
    judged = np.bincount(labels.ravel(), minlength=n + 1)
    judged[0] = 0  # no segment
    if regrow > SIZE_STEPS:
        labels = regrow_labels(labels, mask, z, regrow - SIZE_STEPS, jump)
    # Small objects can be cut away entirely (their border is all edge): what is left of
    # the candidates, away from every segment, forms segments of its own.
    rest, m = scipy.ndimage.label(mask & (labels == 0))
    if m:
        rest_sizes = np.bincount(rest.ravel(), minlength=m + 1)
        # A fringe of a segment (touching it at a similar depth along a border: the steep
        # face of a box whose every pixel was cut) joins that segment; one that hangs on
        # by a few pixels is clutter and dropped; a region that meets segments only
        # across depth jumps is an object of its own (one partly hidden behind another
        # keeps its own label), when it is REST_FLOOR times the smallest object.
        owner, contact = _fringe_owner(rest, m, labels, z, jump)
        attached = contact >= FRINGE_CONTACT * np.sqrt(rest_sizes)
        joined = np.where(attached, owner, 0)[rest]
        labels = np.where(joined > 0, joined, labels)
        big_rest = ((rest_sizes >= REST_FLOOR * size_floors(rest, m, z, min_size,
                                                           size_depth))
                    & (contact == 0))
        big_rest[0] = False
        if big_rest.any():
            ids = np.zeros(m + 1, labels.dtype)
            ids[big_rest] = np.arange(n + 1, n + 1 + int(big_rest.sum()))
            add = ids[rest]
            labels = np.where(add > 0, add, labels)
            n += int(big_rest.sum())
            judged = np.concatenate([judged, rest_sizes[big_rest]])
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    order = np.argsort(-sizes)
    rank = np.zeros(n + 1, np.int32)
    floors = size_floors(labels, n, z, min_size, size_depth)
    big = order[judged[order] >= floors[order]]  # segments only grow after judging
    rank[big] = np.arange(1, len(big) + 1, dtype=np.int32)
    return rank[labels]


def _fringe_owner(rest: np.ndarray, m: int, labels: np.ndarray, z: np.ndarray,
                  jump: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each ``rest`` region (ids 1..m): the segment it touches most often (4- or
    diagonal neighbours at a depth within ``jump`` × depth; 0 where it touches none), and
    how many of its pixels share an edge with one. Both (m + 1,) int."""
    zf = np.where(np.isfinite(z), z, np.float32(np.inf))
    reach = zf * jump
    pairs_r, pairs_l = [], []
    touching = np.zeros(rest.shape, bool)
    h, w = rest.shape
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        dst = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        src = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        with np.errstate(invalid="ignore"):
            ok = ((rest[dst] > 0) & (labels[src] > 0)
                  & (np.abs(zf[src] - zf[dst]) <= reach[dst]))
        pairs_r.append(rest[dst][ok])
        pairs_l.append(labels[src][ok])
        if dy == 0 or dx == 0:
            touching[dst] |= ok
    owner = np.zeros(m + 1, np.int64)
    r = np.concatenate(pairs_r).astype(np.int64)
    if len(r):
        base = int(labels.max()) + 1
        key, counts = np.unique(r * base + np.concatenate(pairs_l), return_counts=True)
        kr, kl = key // base, key % base
        order = np.lexsort((counts, kr))  # by region, most contacts last
        owner[kr[order]] = kl[order]
    contact = np.bincount(rest[touching], minlength=m + 1)
    return owner.astype(labels.dtype), contact


def regrow_labels(labels: np.ndarray, mask: np.ndarray, z: np.ndarray, steps: int,
                  jump: float | np.ndarray) -> np.ndarray:
    """Give unlabelled ``mask`` pixels the label of a labelled 4-neighbour at a similar
    depth (within ``jump`` × depth; the right, left, lower, upper neighbour first),
    ``steps`` times or until nothing changes (a constrained dilation). Each step visits
    only the pixels still waiting, so growing far costs what the thin cuts hold."""
    labels = labels.copy()
    h, w = labels.shape
    flat = labels.reshape(-1)
    zf = np.where(np.isfinite(z), z, np.float32(np.inf)).astype(np.float32).reshape(-1)
    limit = np.asarray(jump, np.float32)
    todo = np.flatnonzero((mask & (labels == 0)).reshape(-1))
    for _ in range(steps):
        if not len(todo):
            break
        row, col = np.divmod(todo, w)
        z_here = zf[todo]
        with np.errstate(invalid="ignore"):
            reach = z_here * (limit.reshape(-1)[todo] if limit.ndim else limit)
        new = np.zeros(len(todo), labels.dtype)
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            r, c = row + dr, col + dc
            inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            nb = np.where(inside, r * w + c, 0)
            lab = np.where(inside, flat[nb], 0)
            with np.errstate(invalid="ignore"):
                take = (new == 0) & (lab > 0) & (np.abs(zf[nb] - z_here) <= reach)
            new[take] = lab[take]
        got = new > 0
        if not got.any():
            break
        flat[todo[got]] = new[got]
        todo = todo[~got]
    return labels
