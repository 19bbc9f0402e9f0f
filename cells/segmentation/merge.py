"""Group surface parts into objects: a mug's inside and handle join its body; a box on a
box stays a box on a box.

Part segmentation (cut at concave creases) splits an object wherever its surface folds
inwards. A part B joins a neighbouring part A (touching in the image within ``gap``
pixels) when B lies within A's height range above the support plane (± ``tolerance``)
and either most of B's footprint on the plane falls inside A's footprint (an inside, a
lid, a bowl's inner wall; a round A's footprint is the wider of its fitted circle and
its rim's) or B is small next to A's object (a handle, under ``small_share`` of its
points) — and in both cases B touches A in space: at least ``min_contact`` of B's points
lie within ``contact`` of A's (a handle grows out of its mug; a small object beside a big
one only meets it in the image). Stacked objects are not merged: the upper one lies above
the lower one's height range (and a part holding both, its valley unseen, is first split
at its two level tops, ``level_split``; a part of two flat colours side by side, at its
colour boundary, ``colour_split``: see part_splits.py) — unless colour says otherwise
(``same_colour``):
parts of one colour (their median chromaticity, r, g, b over their sum) join when they
touch (within ``colour_reach``), whatever their shapes (a cylinder glued on a box, the two
arms of an L), and when a nearer surface covers the whole image gap between them (one
object seen on both sides of what stands in front of it). An island of plane pixels
(``floor_least``) takes part in the merging as a part would: a bowl's floor, as near the
table as the plane's inliers, joins the bowl whose footprint holds it; the table seen
between objects joins nothing and stays the plane. Parts merge into the largest first,
transitively.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy  # scipy.ndimage and .spatial load on first use, not at graph load
from pydantic import Field

from cells.geometry.fits import fit_circle
from cells.geometry.plane import Plane, inside_hull, plane_basis, plane_hull
from cells.segmentation.part_splits import (
    floor_islands,
    part_pixels,
    split_colours,
    split_levels,
)
from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params


RANGE_QUANTILES = (0.02, 0.98)  # a part's height range: of its points' heights
ARC_CHORD = 1.4  # a round footprint's arc spans this × its radius (≥ 90°) or is no circle


def _adjacent_pairs(objects: np.ndarray, gap: int) -> set[tuple[int, int]]:
    """Pairs (a < b) of object ids within ``gap`` pixels of each other in the image."""
    rows, cols = np.flatnonzero(objects.any(axis=1)), np.flatnonzero(objects.any(axis=0))
    if not len(rows):
        return set()
    objects = objects[max(rows[0] - gap, 0):rows[-1] + gap + 1,
                      max(cols[0] - gap, 0):cols[-1] + gap + 1]  # the objects' box
    size = 2 * gap + 1  # a square max filter, as two 1-D passes
    filter1d = scipy.ndimage.maximum_filter1d
    grown = filter1d(filter1d(objects, size, axis=0), size, axis=1)
    both = (objects > 0) & (grown > 0) & (grown != objects)
    a, b = objects[both].astype(np.int64), grown[both].astype(np.int64)
    codes = np.unique(np.minimum(a, b) * 1_000_000 + np.maximum(a, b))
    return {(int(c // 1_000_000), int(c % 1_000_000)) for c in codes}


def _inside_footprint(a: np.ndarray, b: np.ndarray, plane: Plane, tol: float) -> float:
    """Share of b's points whose foot on the plane lies inside a's footprint: when a is
    round, the wider of the circles fitted (Kåsa 1976) to a's foot points — the visible
    front of a mug gives its whole circle — and to its rim's (its top fifth: a bowl's
    flank is a cone, its rim the widest circle), else the convex hull of a's feet. A
    circle counts only when a's feet span ``ARC_CHORD`` × its radius: a round object
    shows at least a quarter of its round, and a short arc (a face bent by noise) fits
    any large circle. A b whose feet centre outside a round a's circle stands beside it
    (a box against a can): none is inside."""
    basis = plane_basis(plane.normal.astype(np.float64))
    ua, ub = a @ basis.T, b @ basis.T
    h = plane.height(a)
    rim = h >= np.quantile(h, 0.8)  # a bowl's flank is a cone: its rim is the circle
    circles = []
    for feet in (ua, ua[rim]):
        circle = fit_circle(feet) if len(feet) >= 8 else None
        if circle is None:
            continue
        centre, r = circle
        on_circle = np.abs(np.linalg.norm(feet - centre, axis=1) - r) < max(tol, 0.1 * r)
        centred = feet - feet.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        chord = float(np.ptp(centred @ axis))  # a short arc fits any large circle
        if on_circle.mean() > 0.7 and r < 0.3 and chord >= ARC_CHORD * r:
            circles.append((r, centre))
    if circles:  # the widest: a bowl's rim, not its foot, bounds what lies within it
        r, centre = max(circles, key=lambda c: c[0])
        if np.linalg.norm(ub.mean(axis=0) - centre) >= r:  # beside it, not within
            return 0.0
        return float((np.linalg.norm(ub - centre, axis=1) < r + tol).mean())
    hull = plane_hull(a, plane.normal, plane.offset)
    return float(inside_hull(b, plane.normal, hull).mean()) if len(hull) >= 3 else 0.0


def _touching(part: dict[str, Any], points: np.ndarray, contact: float) -> int:
    """How many of ``points`` (N, 3) lie within ``contact`` metres of ``part``'s points
    (its KD-tree is built once and kept in the part's record)."""
    if "tree" not in part:
        part["tree"] = scipy.spatial.cKDTree(part["all"])
    d, _ = part["tree"].query(points, distance_upper_bound=contact)
    return int(np.isfinite(d).sum())


def _same_colour(a: dict[str, Any], b: dict[str, Any], limit: float) -> bool:
    """Whether two parts' median chromaticities differ by less than ``limit`` (L1)."""
    return ("chroma" in a and "chroma" in b
            and float(np.abs(a["chroma"] - b["chroma"]).sum()) < limit)


def _bridged_pairs(info: dict[int, dict[str, Any]], adjacent: set[tuple[int, int]],
                   z: np.ndarray, same_colour: float, bridge: float
                   ) -> set[tuple[int, int]]:
    """Pairs (a < b) of parts of one colour (``chroma`` within ``same_colour``) not
    adjacent in the image whose nearest points are within ``bridge`` metres and whose
    image gap, along the line between those two pixels, is all nearer surface (or no
    data): an object split by one in front of it (amodal continuation)."""
    out: set[tuple[int, int]] = set()
    keys = sorted(k for k in info if "chroma" in info[k])
    width = z.shape[1]
    flat_z = z.reshape(-1)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            A, B = info[a], info[b]
            if (a, b) in adjacent or not _same_colour(A, B, same_colour):
                continue
            if "tree" not in A:
                A["tree"] = scipy.spatial.cKDTree(A["all"])
            d, j = A["tree"].query(B["all"], distance_upper_bound=bridge)
            if not np.isfinite(d).any():
                continue
            k = int(np.argmin(d))
            pa, pb = int(A["pixels"][j[k]]), int(B["pixels"][k])
            (ra, ca), (rb, cb) = divmod(pa, width), divmod(pb, width)
            steps = max(abs(ra - rb), abs(ca - cb))
            if steps < 2:
                continue
            t = np.linspace(0, 1, steps + 1)[1:-1]
            line = (np.rint(ra + t * (rb - ra)).astype(int) * width
                    + np.rint(ca + t * (cb - ca)).astype(int))
            seen = flat_z[line]
            far = min(flat_z[pa], flat_z[pb])
            with np.errstate(invalid="ignore"):
                covered = ~np.isfinite(seen) | (seen < far - 0.01)
            if covered.all():
                out.add((a, b))
    return out


class MergeParts(Cell):
    """Merge surface parts into objects (labels stay 0 none, 1 plane, 2.. objects)."""

    inputs = (Input("cloud", PointCloud, "organized cloud the part labels belong to"),
              Input("labels", np.ndarray, "part labels: 0 none, 1 plane, 2.. parts"),
              Input("plane", Plane | None, "support plane"))
    outputs = (Output("labels", np.ndarray, "object labels, largest first"),)

    class Params(Params):
        gap: int = Field(4, ge=1, description="Parts this close (pixels) are neighbours.")
        tolerance: float = Field(0.01, ge=0, description="Height-range slack, metres.")
        inside_share: float = Field(0.6, gt=0, le=1, description="Share of a part's "
                                    "footprint inside its neighbour's to join it.")
        small_share: float = Field(0.2, gt=0, le=1, description="A part this small "
                                   "next to a bigger object (share of its points) joins "
                                   "it.")
        contact: float = Field(0.01, gt=0, description="Points of two parts this close "
                               "(metres) touch.")
        min_contact: int = Field(30, ge=1, description="Touching points a part needs "
                                 "to join its neighbour.")
        same_colour: float = Field(0.0, ge=0, description="Parts that touch and whose "
                                   "median chromaticity (r, g, b over their sum) differs "
                                   "by less than this (L1) join whatever their shapes: "
                                   "one object of several parts, a cylinder on a box (0: "
                                   "off; needs the cloud's colours).")
        bridge: float = Field(0.1, ge=0, description="Two parts of one colour apart in "
                              "the image join when a nearer surface covers the gap "
                              "between them and their points are this close (m): one "
                              "object seen on both sides of what stands in front of it.")
        colour_contact: int = Field(5, ge=1, description="Touching points two parts of "
                                    "one colour need to join (their joint may be mostly "
                                    "hidden).")
        level_split: float = Field(0.0, ge=0, description="A part holding two level "
                                   "tops this far apart in height (metres) is split in "
                                   "two before merging: a box on a box (0: off; needs the "
                                   "cloud's normals).")
        level_least: int = Field(30, ge=1, description="Pixels each of the two tops needs "
                                 "(and each piece) for level_split.")
        colour_reach: float = Field(0.02, gt=0, description="Points of two parts of one "
                                    "colour this close (metres) touch: the rim between a "
                                    "bowl's inner and outer walls may be cut away.")
        colour_split: float = Field(0.0, ge=0, description="A part whose pixels fall in "
                                    "two flat colours this far apart (median "
                                    "chromaticity, L1), each one coherent region, is "
                                    "split in two before merging: two plain objects "
                                    "flush in a row (0: off; needs the cloud's colours).")
        colour_least: int = Field(60, ge=1, description="Pixels each of the two colours "
                                  "needs for colour_split.")
        floor_least: int = Field(0, ge=0, description="An island of plane pixels (apart "
                                 "from the plane's largest region) this big joins the "
                                 "part whose footprint holds it, as a part would: a "
                                 "bowl's floor (0: off).")

    def process(self, cloud: PointCloud, labels: np.ndarray, plane: Plane | None
                ) -> dict[str, Any]:
        if plane is None or labels.max(initial=0) < 2:  # no part: nothing to split or join
            return {"labels": labels}
        p = self.params
        if p.level_split > 0:
            labels = split_levels(labels, cloud, plane, p.level_split, p.level_least)
        if p.colour_split > 0 and cloud.colors is not None:
            labels = split_colours(labels, cloud.colors, p.colour_least, p.colour_split)
        islands = np.zeros(0, np.int64)
        if p.floor_least > 0:
            labels, islands = floor_islands(labels, p.floor_least)
        objects = np.where(labels >= 2, labels - 1, 0).astype(np.int32)
        n = int(objects.max())
        info: dict[int, dict[str, Any]] = {}
        colours = cloud.colors if p.same_colour > 0 else None
        for idx in part_pixels(labels):
            k = int(labels.reshape(-1)[idx[0]]) - 1
            at = np.divmod(idx, labels.shape[1])  # rows, columns: no copy of a strided image
            heights = plane.height(cloud.points[at])
            finite = np.isfinite(heights)
            if finite.sum() < 3:
                continue
            idx, at = idx[finite], (at[0][finite], at[1][finite])
            part_pts = cloud.points[at]
            lo, hi = np.quantile(heights[finite], RANGE_QUANTILES)  # strays stretch none
            info[k] = {"size": len(idx), "lo": float(lo), "hi": float(hi),
                       "pts": part_pts[:: max(1, len(idx) // 400)], "all": part_pts,
                       "pixels": idx}
            if colours is not None:
                rgb = colours[at].astype(np.float64)
                info[k]["chroma"] = np.median(rgb / (rgb.sum(axis=1, keepdims=True) + 1),
                                              axis=0)
        parent = list(range(n + 1))

        def root(k: int) -> int:
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        adjacent = _adjacent_pairs(objects, p.gap)
        bridged = (set() if colours is None else _bridged_pairs(
            info, adjacent, cloud.points[..., 2], p.same_colour, p.bridge))
        pairs = sorted(adjacent | bridged,
                       key=lambda ab: -max(info.get(ab[0], {}).get("size", 0),
                                           info.get(ab[1], {}).get("size", 0)))
        # per merged group (keyed by root): points and height range above the plane
        group = {k: [v["size"], v["lo"], v["hi"]] for k, v in info.items()}
        for a, b in pairs:
            if a not in info or b not in info or root(a) == root(b):
                continue
            if group[root(a)][0] >= group[root(b)][0]:
                big, small = a, b
            else:
                big, small = b, a
            A, B = info[big], info[small]
            _, lo, hi = group[root(big)]
            if (a, b) in bridged or (_same_colour(A, B, p.same_colour) and _touching(
                    A, B["all"], p.colour_reach) >= p.colour_contact):
                joins = True
            elif B["lo"] < lo - p.tolerance or B["hi"] > hi + p.tolerance:
                continue
            else:
                joins = (group[root(small)][0] < p.small_share * group[root(big)][0]
                         and _touching(A, B["all"], p.contact) >= p.min_contact)
                if not joins:
                    joins = _inside_footprint(A["pts"], B["pts"], plane,
                                              p.tolerance) >= p.inside_share
            if joins:
                rb, rs = root(big), root(small)
                parent[rs] = rb
                size, lo2, hi2 = group.pop(rs)
                group[rb] = [group[rb][0] + size, min(group[rb][1], lo2),
                             max(group[rb][2], hi2)]
        roots = np.array([root(k) for k in range(n + 1)])
        island_parts = islands - 1  # part labels 2.. are objects 1..
        with_part = np.zeros(n + 1, bool)  # groups holding a part that is no island
        with_part[roots[np.setdiff1d(np.arange(1, n + 1), island_parts)]] = True
        alone = island_parts[~with_part[roots[island_parts]]]
        roots[alone] = 0  # islands that joined no part are the plane again
        merged = roots[objects]
        sizes = np.bincount(merged.reshape(-1), minlength=n + 1)
        sizes[0] = 0
        order = np.argsort(-sizes)
        rank = np.zeros(n + 1, np.uint32)
        keep = order[sizes[order] > 0]
        rank[keep] = np.arange(2, len(keep) + 2, dtype=np.uint32)
        out = np.where(objects > 0, rank[merged], labels).astype(np.uint32)
        out[np.isin(objects, alone)] = 1
        return {"labels": out}
