"""What MergeParts does to the part labels before it merges: cut a part that holds two
objects the part segmentation could not tell apart, and lift islands of plane pixels
that may belong to an object.

Each takes part labels (H, W; 0 none, 1 plane, 2.. parts) and returns new ones; the
pieces are parts again, for the merging to judge (one colour joins a stepped block
again; an island that joins nothing is the plane again).

- ``split_levels``: two level tops at two heights, a box on a box whose valley no crease
  test saw;
- ``split_colours``: two flat colours, each one coherent region, side by side: two plain
  objects flush in a row, whose fronts no depth step or crease tells apart;
- ``floor_islands``: a bowl's floor, within the plane's inlier distance of the table.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import scipy  # scipy.ndimage loads on first use, not at graph load

from cells.geometry.plane import Plane, inside_hull, plane_hull
from cells.types import PointCloud

GAP_SHARE = 0.33  # two level tops: a gap of this share of their step between their heights
FLAT_RATIO = 12.0  # two flat colours: their medians this many spreads (MAD) apart
LIT = 20  # r + g + b below this (0..765): too dark for its chromaticity to mean much
COHERENT = 0.9  # share of a colour's pixels its largest connected region holds
SAMPLE = 500  # pixels of a part the colour test looks at, evenly spread


def part_pixels(labels: np.ndarray) -> Iterator[np.ndarray]:
    """The flat pixel indices of each part (labels 2..), in label order, grouped by one
    sort rather than one pass over the image per part."""
    flat = labels.reshape(-1)
    members = np.flatnonzero(flat >= 2)
    members = members[np.argsort(flat[members], kind="stable")]
    starts = np.flatnonzero(np.diff(flat[members], prepend=-1))
    for idx in np.split(members, starts[1:]):
        if len(idx):
            yield idx


def split_levels(labels: np.ndarray, cloud: PointCloud, plane: Plane, step: float,
                 least: int, level: float = 0.9) -> np.ndarray:
    """Part labels with each part that holds two level tops (pixels whose normal is within
    ``level`` (cosine) of the plane's), each of ``least`` pixels, split in two: a box on a
    box. The tops part at the widest gap in the level pixels' heights that leaves
    ``least`` on each side; their median heights are ``step`` metres or more apart and the
    gap is at least ``GAP_SHARE`` of it (noise blurs the gap; a slope has none). The upper
    object is what lies above the lower top and what stands within the upper top's
    footprint (a tall box beside a short one keeps its foot); the rest is the lower."""
    if cloud.normals is None:
        return labels
    out = labels.copy()
    normal = plane.normal.astype(np.float32)
    next_id = int(labels.max()) + 1
    for idx in part_pixels(labels):
        at = np.divmod(idx, labels.shape[1])  # rows, columns: no copy of a strided image
        part_pts = cloud.points[at]
        h = plane.height(part_pts)
        with np.errstate(invalid="ignore"):
            lv = np.abs(cloud.normals[at] @ normal) > level
        lv &= np.isfinite(h)
        if lv.sum() < 2 * least:
            continue
        hl = np.sort(h[lv])
        gaps = np.diff(hl)[least - 1:len(hl) - least]  # each side keeps ``least``
        cut = int(np.argmax(gaps)) + least - 1
        low_top = float(np.median(hl[:cut + 1]))
        if gaps.max() < step * GAP_SHARE or np.median(hl[cut + 1:]) - low_top < step:
            continue
        upper_top = lv & (h > (hl[cut] + hl[cut + 1]) / 2)
        hull = plane_hull(part_pts[upper_top], plane.normal, plane.offset)
        if len(hull) < 3:
            continue
        with np.errstate(invalid="ignore"):
            above = h > low_top + 0.5 * step
        upper = above | inside_hull(part_pts, plane.normal, hull)
        if upper.sum() < least or (~upper).sum() < least:
            continue
        out.reshape(-1)[idx[upper]] = next_id
        next_id += 1
    return out


def _two_colours(chroma: np.ndarray, least: int, separation: float
                 ) -> Callable[[np.ndarray], np.ndarray] | None:
    """A test of which chromaticities (M, 3) fall in the first of two flat colours of
    ``chroma`` (N, 3; r, g, b over their sum) whose medians are ``separation`` or more
    apart (L1), or None. The split is the one along their principal axis that best
    separates them (Otsu, "A threshold selection method from gray-level histograms",
    IEEE SMC 1979), each side ``least`` or more, kept when, along that axis, the two
    sides' medians lie ``FLAT_RATIO`` spreads (median absolute deviations) apart."""
    mean = chroma.mean(axis=0)
    centred = chroma - mean
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    t = centred @ axis
    order = np.argsort(t)
    ts = t[order]
    n = len(ts)
    k = np.arange(least, n - least + 1)
    cum = np.cumsum(ts)
    low_mean, high_mean = cum[k - 1] / k, (cum[-1] - cum[k - 1]) / (n - k)
    cut = int(k[np.argmax(k * (n - k) * (high_mean - low_mean) ** 2)])
    low, high = ts[:cut], ts[cut:]
    low_median, high_median = low[len(low) // 2], high[len(high) // 2]  # both sorted
    if high_median - low_median < separation / np.sqrt(3):  # a quick pre-test (L1 ≤ √3·L2)
        return None
    spread = max(np.median(np.abs(low - low_median)), np.median(np.abs(high - high_median)))
    if high_median - low_median < FLAT_RATIO * spread:
        return None
    first = np.zeros(n, bool)
    first[order[:cut]] = True
    apart = np.abs(np.median(chroma[first], axis=0) - np.median(chroma[~first], axis=0))
    if apart.sum() < separation:
        return None
    threshold = (ts[cut - 1] + ts[cut]) / 2
    return lambda c: (c - mean) @ axis < threshold


def _lit_chromaticity(colours: np.ndarray, rows: np.ndarray, cols: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Chromaticities (M, 3; r, g, b over their sum) of the lit ones of the pixels at
    ``rows``, ``cols`` (N,) of ``colours`` (H, W, 3), gathered without copying a strided
    image, and which of them are lit (N,)."""
    rgb = colours[rows, cols].astype(np.float64)
    total = rgb.sum(axis=1)
    lit = total > LIT
    return rgb[lit] / total[lit, None], lit


def split_colours(labels: np.ndarray, colours: np.ndarray, least: int,
                  separation: float) -> np.ndarray:
    """Part labels with each part whose lit pixels fall in two flat colours, each
    ``least`` pixels or more (``_two_colours``), their median chromaticities ``separation``
    or more apart (L1), and each colour one coherent region (its largest 8-connected
    region holds ``COHERENT`` of it: not the letters of a print), split in two: the
    second colour's region is a part of its own. Two plain objects flush in a row show
    no depth step and no crease between their fronts; only their colours tell them.
    ``colours`` (H, W, 3) uint8. On every part of the 13 real scenes in ../shared/data
    (printed boxes, cans, cups) the two sides' medians lay at most 5.8 spreads apart,
    under ``FLAT_RATIO``; a plain face beside a print whose ground is mostly bare would
    be cut."""
    out = labels.copy()
    width = labels.shape[1]
    next_id = int(labels.max()) + 1
    for idx in part_pixels(labels):
        if len(idx) < 2 * least:
            continue
        rows, cols = np.divmod(idx, width)
        step = -(-len(idx) // SAMPLE)  # the test looks at an even sample of the part
        sample_least = -(-least // step)
        chroma, _ = _lit_chromaticity(colours, rows[::step], cols[::step])
        if len(chroma) < 2 * sample_least:
            continue
        in_first = _two_colours(chroma, sample_least, separation)
        if in_first is None:
            continue
        chroma, lit = _lit_chromaticity(colours, rows, cols)
        first = in_first(chroma)
        if min(first.sum(), (~first).sum()) < least:
            continue
        pix, rows, cols = idx[lit], rows[lit], cols[lit]
        grid = np.zeros((np.ptp(rows) + 1, np.ptp(cols) + 1), np.int8)
        grid[rows - rows.min(), cols - cols.min()] = np.where(first, 1, 2)
        regions = []
        for colour in (1, 2):
            region, _ = scipy.ndimage.label(grid == colour, structure=np.ones((3, 3), bool))
            sizes = np.bincount(region.reshape(-1))[1:]
            if sizes.max() < COHERENT * sizes.sum():
                break
            regions.append(region == int(np.argmax(sizes)) + 1)
        else:
            second = regions[1][rows - rows.min(), cols - cols.min()]
            out.reshape(-1)[pix[second]] = next_id
            next_id += 1
    return out


def floor_islands(labels: np.ndarray, least: int) -> tuple[np.ndarray, np.ndarray]:
    """Part labels with each island of support-plane pixels (label 1, 8-connected, apart
    from the plane's largest region, at least ``least`` pixels) made a part of its own,
    and the ids (K,) of those new parts. A bowl's floor lies within the plane's inlier
    distance of the table: the merging joins it to the bowl whose footprint holds it; an
    island that joins nothing is the plane again (the table seen between objects)."""
    regions, n = scipy.ndimage.label(labels == 1, structure=np.ones((3, 3), bool))
    if n < 2:
        return labels, np.zeros(0, np.int64)
    sizes = np.bincount(regions.reshape(-1), minlength=n + 1)
    sizes[0] = 0
    keep = np.flatnonzero(sizes >= least)
    keep = keep[keep != int(np.argmax(sizes))]
    if not len(keep):
        return labels, np.zeros(0, np.int64)
    ids = np.zeros(n + 1, np.int64)
    ids[keep] = int(labels.max()) + 1 + np.arange(len(keep))
    grown = ids[regions]
    return np.where(grown > 0, grown, labels).astype(labels.dtype), ids[keep]
