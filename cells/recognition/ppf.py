"""Point-pair-feature voting: Drost, Ulrich, Navab & Ilic, "Model Globally, Match Locally:
Efficient and Robust 3D Object Recognition", CVPR 2010.

Every pair of model points (m_r, m_i) with normals is described by
F = (‖d‖, ∠(n_r, d), ∠(n_i, d), ∠(n_r, n_i)), quantized, and stored in a table with the
angle α_m that turns the pair, once m_r is at the origin with n_r along x, into a
canonical half-plane. A scene reference point s_r paired with its neighbours looks its
pairs up; each hit votes for (model point m_r, α = α_m − α_s). The peaks give poses
T = T_s⁻¹ R_x(α) T_m, which are clustered and averaged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from cells.recognition.grid import build_grid, cell_range


def _align(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms moving each point to the origin with its normal along +x."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    x = np.array([1.0, 0, 0])
    axis = np.cross(n, x)
    s = np.linalg.norm(axis, axis=1)
    c = n @ x
    angle = np.arctan2(s, c)
    axis = np.where(s[:, None] > 1e-9, axis / np.maximum(s, 1e-12)[:, None],
                    np.array([0.0, 0, 1]))
    k = np.zeros((len(n), 3, 3))
    k[:, 0, 1], k[:, 0, 2] = -axis[:, 2], axis[:, 1]
    k[:, 1, 0], k[:, 1, 2] = axis[:, 2], -axis[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -axis[:, 1], axis[:, 0]
    r = (np.eye(3) + np.sin(angle)[:, None, None] * k +
         (1 - np.cos(angle))[:, None, None] * (k @ k))
    t = np.zeros((len(n), 4, 4))
    t[:, :3, :3] = r
    t[:, :3, 3] = -np.einsum("nij,nj->ni", r, points)
    t[:, 3, 3] = 1
    return t


def _angles(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The point pair feature: distance (m) and the angles ∠(n1, d), ∠(n2, d), ∠(n1, n2)
    (radians) of pairs (P, 3)."""
    d = p2 - p1
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    dn = d / np.maximum(dist, 1e-12)[:, None]
    f2 = np.arccos(np.clip(np.einsum("ij,ij->i", n1, dn), -1, 1))
    f3 = np.arccos(np.clip(np.einsum("ij,ij->i", n2, dn), -1, 1))
    f4 = np.arccos(np.clip(np.einsum("ij,ij->i", n1, n2), -1, 1))
    return dist, f2, f3, f4


def _angle_bins(angle_step: float) -> int:
    """Quantization bins of one feature angle in [0, π] (radians per bin ``angle_step``)."""
    return int(np.ceil(np.pi / angle_step)) + 1


LUT_CELLS = 2048  # cells of [-1, 1] in the angle-bin lookup (finer than any bin's cosines)


def angle_bin_table(angle_step: float) -> tuple[np.ndarray, np.ndarray]:
    """The lookup that gives ``floor(arccos(c) / angle_step)`` without an arccos
    (``_angle_bin``): that bin at each of ``LUT_CELLS + 1`` cosines evenly over [-1, 1],
    and the bin edges' cosines cos(k · angle_step). A cell of the lookup holds at most
    one edge (for steps above 2.6°), so a cosine's bin is its cell's, or one less past
    the edge."""
    grid = np.linspace(-1.0, 1.0, LUT_CELLS + 1)
    lut = np.floor(np.arccos(grid) / angle_step).astype(np.int64)
    edges = np.cos(np.arange(_angle_bins(angle_step) + 1) * angle_step)
    return lut, edges


@numba.njit(cache=True, nogil=True, inline="always")
def _angle_bin(c: float, lut: np.ndarray, edges: np.ndarray) -> int:
    """``floor(arccos(c) / angle_step)`` of a cosine c in [-1, 1] (``angle_bin_table``)."""
    j = min(int((c + 1.0) * (LUT_CELLS / 2)), LUT_CELLS)
    b = lut[j]
    if b > 0 and c > edges[b]:
        b -= 1
    return b


def _key(dist: np.ndarray, f2: np.ndarray, f3: np.ndarray, f4: np.ndarray,
         dist_step: float, angle_step: float, dist_bins: int) -> np.ndarray:
    """Quantized feature → one integer in [0, dist_bins · nb³) (distances beyond the
    last bin are clipped into it)."""
    nb = _angle_bins(angle_step)
    q_d = np.minimum(np.floor(dist / dist_step).astype(np.int64), dist_bins - 1)
    return (((q_d * nb + np.floor(f2 / angle_step).astype(np.int64)) * nb +
             np.floor(f3 / angle_step).astype(np.int64)) * nb +
            np.floor(f4 / angle_step).astype(np.int64))


def _alpha(align: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Angle about x that brings the aligned partner into the half-plane y > 0, z = 0."""
    p = np.einsum("nij,nj->ni", align[:, :3, :3], other) + align[:, :3, 3]
    return np.arctan2(-p[:, 2], p[:, 1])


@dataclass
class PPFModel:
    """A model's point pair table: entries sorted by feature key; ``starts[key]`` is the
    first entry of that key (a dense index over the whole key space)."""

    points: np.ndarray
    normals: np.ndarray
    align: np.ndarray
    keys: np.ndarray  # sorted feature keys
    ref: np.ndarray  # model reference point index per key entry
    alpha: np.ndarray
    dist_step: float
    angle_step: float
    min_normal_angle: float = 0.0
    starts: np.ndarray | None = None
    dist_bins: int = 0
    weight: np.ndarray | None = None  # (entries,) float32 votes per entry: 1 unless thinned
    _voting: dict = field(default_factory=dict, repr=False)

    def voting_entries(self, angle_bins: int) -> tuple[np.ndarray, np.ndarray]:
        """Per table entry, for ``angle_bins`` α bins: its accumulator row's first cell
        (model reference point · angle_bins) and α_m in bins (kept once computed)."""
        if angle_bins not in self._voting:
            self._voting[angle_bins] = ((self.ref * angle_bins).astype(np.int32),
                                        self.alpha * (angle_bins / (2 * np.pi)))
        return self._voting[angle_bins]

    def lookup(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(first entry, count) of each key."""
        lo = self.starts[keys]
        return lo, self.starts[keys + 1] - lo


def build_model(points: np.ndarray, normals: np.ndarray, dist_step: float,
                angle_step: float, min_normal_angle: float = 0.0,
                max_entries: int = 0) -> PPFModel:
    """The model's hash table of point pair features (all ordered pairs whose normals
    differ by at least ``min_normal_angle`` radians).

    Pairs of (near-)parallel normals are left out when asked: on flat-faced parts they are
    most of the pairs, every face matches every other alike, and they flood the votes
    (and the time) without telling poses apart; pairs across edges carry the pose.

    A key with more than ``max_entries`` entries (0: no limit) keeps that many, evenly
    spread over its entries, each weighing the share it stands for: a repetitive part
    (the stair of a step) has keys of hundreds of entries, most of the voting's work, and
    their votes keep their expected sum."""
    n = len(points)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = i != j
    i, j = i[keep], j[keep]
    dist, f2, f3, f4 = _angles(points[i], normals[i], points[j], normals[j])
    keep = f4 >= min_normal_angle
    i, j = i[keep], j[keep]
    align = _align(points, normals)
    dist_bins = int(np.floor(dist.max() / dist_step)) + 2 if len(dist) else 1
    keys = _key(dist[keep], f2[keep], f3[keep], f4[keep], dist_step, angle_step, dist_bins)
    alpha = _alpha(align[i], points[j])
    order = np.argsort(keys, kind="stable")
    keys, ref, alpha = keys[order], i[order], alpha[order]
    nb = _angle_bins(angle_step)
    space = dist_bins * nb ** 3
    weight = np.ones(len(keys), np.float32)
    if max_entries:
        keys, ref, alpha, weight = _thin_keys(keys, ref, alpha, space, max_entries)
    starts = np.zeros(space + 1, np.int64)
    np.cumsum(np.bincount(keys, minlength=space), out=starts[1:])
    return PPFModel(points, normals, align, keys, ref, alpha, dist_step, angle_step,
                    min_normal_angle, starts, dist_bins, weight)


def _thin_keys(keys: np.ndarray, ref: np.ndarray, alpha: np.ndarray, space: int,
               most: int) -> tuple[np.ndarray, ...]:
    """Sorted table entries with at most ``most`` per key: of a key's c > most entries the
    ones at ranks ⌊k·c / most⌋, each weighing c / most."""
    count = np.bincount(keys, minlength=space)
    first = np.cumsum(count) - count
    c = count[keys]
    rank = np.arange(len(keys)) - first[keys]
    keep = (c <= most) | ((rank * most) // c != ((rank - 1) * most) // c)
    weight = np.where(c > most, c / most, 1.0).astype(np.float32)
    return keys[keep], ref[keep], alpha[keep], weight[keep]


def vote(model: PPFModel, scene_pts: np.ndarray, scene_nrm: np.ndarray,
         refs: np.ndarray, reach: float, angle_bins: int = 30, chunk: int = 64,
         peaks: int = 1, threads: int = 1, chroma: np.ndarray | None = None,
         max_chroma_difference: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Pose candidates (P, 4, 4) model → scene and their votes (P,): the ``peaks`` best
    (model point, α) cells of each scene reference point, paired with every scene point
    within ``reach`` (m) of it; references are voted ``chunk`` at a time so memory stays
    bounded, the chunks on ``threads`` threads (the kernels release the GIL). With
    ``chroma`` (N, 3), the scene points' chromaticity (``colour.chromaticity``), only
    pairs whose colours differ by at most ``max_chroma_difference`` (L1) vote: the others
    span two objects (an unknown, NaN, colour pairs with any)."""
    from cells.parallel import thread_map
    pts = np.ascontiguousarray(scene_pts, np.float64)
    gate = np.isfinite(max_chroma_difference) and chroma is not None
    colours = np.ascontiguousarray(chroma if gate else np.zeros((0, 3)), np.float64)
    grid = build_grid(pts, float(reach))
    chunks = thread_map(lambda start: _vote_chunk(model, pts, scene_nrm,
                                                  refs[start:start + chunk], reach,
                                                  angle_bins, grid, peaks, colours,
                                                  float(max_chroma_difference)),
                        range(0, len(refs), chunk), threads)
    if not chunks:
        return np.zeros((0, 4, 4)), np.zeros(0)
    return (np.concatenate([p for p, _ in chunks]),
            np.concatenate([v for _, v in chunks]))


def _vote_chunk(model: PPFModel, scene_pts: np.ndarray, scene_nrm: np.ndarray,
                refs: np.ndarray, reach: float, angle_bins: int,
                grid: tuple[np.ndarray, ...], peaks: int, chroma: np.ndarray,
                max_chroma_difference: float) -> tuple[np.ndarray, np.ndarray]:
    first, partner = _pairs_in_reach(scene_pts, np.asarray(refs, np.int64), reach, *grid,
                                     chroma, max_chroma_difference)
    s_align = _align(scene_pts[refs], scene_nrm[refs])
    k = min(peaks, len(model.points) * angle_bins)
    row_start, alpha_bins = model.voting_entries(angle_bins)
    lut, edges = angle_bin_table(model.angle_step)
    cells, votes = _vote_peaks(first, partner, refs, scene_pts, scene_nrm, s_align,
                               model.starts, row_start, alpha_bins, model.weight,
                               model.dist_step, lut, edges, model.dist_bins,
                               _angle_bins(model.angle_step), np.cos(model.min_normal_angle),
                               angle_bins, len(model.points), k)
    rr = np.repeat(np.arange(len(refs)), k)
    c, votes = cells.reshape(-1), votes.reshape(-1)
    has = votes > 0
    c, rr, votes = c[has], rr[has], votes[has]
    a_bin = c % angle_bins
    m_ref = c // angle_bins
    angle = (a_bin + 0.5) / angle_bins * 2 * np.pi - np.pi
    rx = np.zeros((len(c), 4, 4))
    rx[:, 0, 0] = 1
    rx[:, 1, 1], rx[:, 1, 2] = np.cos(angle), -np.sin(angle)
    rx[:, 2, 1], rx[:, 2, 2] = np.sin(angle), np.cos(angle)
    rx[:, 3, 3] = 1
    poses = np.linalg.inv(s_align[rr]) @ rx @ model.align[m_ref]
    return poses, votes.astype(float)


@numba.njit(cache=True, nogil=True)
def _pairs_in_reach(points: np.ndarray, refs: np.ndarray, reach: float, lo: np.ndarray,
                    cell: float, dims: np.ndarray, starts: np.ndarray, order: np.ndarray,
                    chroma: np.ndarray, max_chroma_difference: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Every point within ``reach`` of each reference (the reference itself included),
    from the cells of ``grid.build_grid`` the ball of ``reach`` around it touches: the partners
    of refs[r] are partner[first[r]:first[r + 1]]. With ``chroma`` (N, 3) non-empty, a
    partner whose chromaticity differs from the reference's by more than
    ``max_chroma_difference`` (L1) is left out (NaN differences are not)."""
    n_refs = len(refs)
    first = np.zeros(n_refs + 1, np.int64)
    gate = len(chroma) > 0
    reach2 = reach * reach
    for sweep in range(2):  # count, then fill
        if sweep == 1:
            for r in range(n_refs):
                first[r + 1] += first[r]
            partner = np.zeros(first[n_refs], np.int64)
        else:
            partner = np.zeros(0, np.int64)
        for r in range(n_refs):
            i = refs[r]
            p = points[i]
            at = first[r]
            i0, i1, j0, j1, k0, k1 = cell_range(p, reach, lo, cell, dims)
            for x in range(i0, i1 + 1):
                for y in range(j0, j1 + 1):
                    for z in range(k0, k1 + 1):
                        c = (x * dims[1] + y) * dims[2] + z
                        for o in range(starts[c], starts[c + 1]):
                            j = order[o]
                            d0 = points[j, 0] - p[0]
                            d1 = points[j, 1] - p[1]
                            d2 = points[j, 2] - p[2]
                            if d0 * d0 + d1 * d1 + d2 * d2 > reach2:
                                continue
                            if gate and (abs(chroma[j, 0] - chroma[i, 0]) +
                                         abs(chroma[j, 1] - chroma[i, 1]) +
                                         abs(chroma[j, 2] - chroma[i, 2]) >
                                         max_chroma_difference):
                                continue
                            if sweep == 0:
                                first[r + 1] += 1
                            else:
                                partner[at] = j
                                at += 1
    return first, partner


@numba.njit(cache=True, nogil=True)
def _vote_peaks(first: np.ndarray, partner: np.ndarray, refs: np.ndarray,
                scene_pts: np.ndarray, scene_nrm: np.ndarray, s_align: np.ndarray,
                starts: np.ndarray, m_row: np.ndarray, m_alpha_bins: np.ndarray,
                m_weight: np.ndarray, dist_step: float, angle_lut: np.ndarray,
                angle_edges: np.ndarray, dist_bins: int, nb: int, max_cos: float,
                angle_bins: int,
                model_points: int, peaks: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``peaks`` best accumulator cells (model reference point · angle_bins + α bin)
    of each reference and their votes, both (len(refs), peaks), most votes first (the
    lowest cell among equals), from the scene pairs (reference refs[r], partner[o]) for o
    in first[r]:first[r + 1] (``_pairs_in_reach``).

    Each pair whose normals differ enough (cosine at most ``max_cos``) is described as
    ``_angles`` and ``_key`` do (the angle bins by lookup, ``angle_bin_table``, not
    arccos), looked up in the model table, and adds each matching
    entry's weight ``m_weight`` (1 unless the table is thinned) to (model reference point,
    α = α_m − α_s, ``_alpha``): ``m_row`` is the entry's reference point · angle_bins,
    ``m_alpha_bins`` its α_m in bins (``PPFModel.voting_entries``). The pairs are taken
    reference by reference into one accumulator row (model_points · angle_bins) that
    stays in cache, with none of the per-pair arrays (millions per scene) the same steps
    in numpy allocate; for one peak the row's running best is kept as it fills, with no
    scan of the row."""
    n_refs = len(refs)
    width = model_points * angle_bins
    cells = np.zeros((n_refs, peaks), np.int64)
    votes = np.zeros((n_refs, peaks), np.float32)
    acc = np.zeros(width, np.float32)
    per_radian = angle_bins / (2 * np.pi)
    # the α bins summed below lie in [0, 3 · angle_bins]: their remainders, looked up
    wrap = np.zeros(4 * angle_bins, np.int64)
    for a in range(len(wrap)):
        wrap[a] = a % angle_bins
    top, top_cell = np.float32(0), 0  # the row's peak so far (peaks == 1)
    for r in range(n_refs):
        i = refs[r]
        n1 = scene_nrm[i]
        t = s_align[r]
        for o in range(first[r], first[r + 1]):
            j = partner[o]
            if i == j:
                continue
            n2 = scene_nrm[j]
            c12 = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2]
            if c12 > max_cos:
                continue
            d0 = scene_pts[j, 0] - scene_pts[i, 0]
            d1 = scene_pts[j, 1] - scene_pts[i, 1]
            d2 = scene_pts[j, 2] - scene_pts[i, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            inv = 1.0 / max(dist, 1e-12)
            c1 = (n1[0] * d0 + n1[1] * d1 + n1[2] * d2) * inv
            c2 = (n2[0] * d0 + n2[1] * d1 + n2[2] * d2) * inv
            b2 = _angle_bin(min(max(c1, -1.0), 1.0), angle_lut, angle_edges)
            b3 = _angle_bin(min(max(c2, -1.0), 1.0), angle_lut, angle_edges)
            b4 = _angle_bin(min(max(c12, -1.0), 1.0), angle_lut, angle_edges)
            q_d = min(np.int64(np.floor(dist / dist_step)), dist_bins - 1)
            key = ((q_d * nb + b2) * nb + b3) * nb + b4
            lo, hi = starts[key], starts[key + 1]
            if lo == hi:
                continue
            p = scene_pts[j]
            y = t[1, 0] * p[0] + t[1, 1] * p[1] + t[1, 2] * p[2] + t[1, 3]
            z = t[2, 0] * p[0] + t[2, 1] * p[1] + t[2, 2] * p[2] + t[2, 3]
            # α bin of α_m − α_s, a turn added so the sum is positive and truncates down
            a_s = (3 * np.pi - np.arctan2(-z, y)) * per_radian
            for e in range(lo, hi):
                c = m_row[e] + wrap[np.int64(m_alpha_bins[e] + a_s)]
                acc[c] += m_weight[e]
                # votes only grow: the running best is the row's peak at the end
                if acc[c] > top or (acc[c] == top and c < top_cell):
                    top, top_cell = acc[c], c
        if peaks == 1:
            cells[r, 0], votes[r, 0] = top_cell, top
        else:
            for k in range(peaks):
                best = 0
                for c in range(1, width):
                    if acc[c] > acc[best]:
                        best = c
                cells[r, k], votes[r, k] = best, acc[best]
                acc[best] = -1  # taken; the row is cleared below
        for c in range(width):
            acc[c] = 0
        top, top_cell = np.float32(0), 0
    return cells, votes


KERNELS = (_pairs_in_reach, _vote_peaks)  # checked by warmup.cached


def warm_up() -> None:
    """Compile the kernels into numba's cache with the types a run uses
    (``warmup.KernelWarmup``): a small synthetic part's table voted on by itself, with
    and without the colour gate."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.02, 0.02, (40, 3))
    normals = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    table = build_model(pts, normals, 0.004, np.radians(12), np.radians(25))
    refs = np.arange(0, len(pts), 6)
    vote(table, pts, normals, refs, 0.04)
    vote(table, pts, normals, refs, 0.04, chroma=np.full((len(pts), 3), 1 / 3),
         max_chroma_difference=0.05)


def cluster_poses(poses: np.ndarray, votes: np.ndarray, max_shift: float,
                  max_angle: float, top: int, average: bool = False,
                  centre: np.ndarray | None = None, spread: float = 0.0
                  ) -> list[np.ndarray]:
    """Greedy clustering of pose candidates (most votes first): each unclustered
    candidate takes every unclustered one within ``max_shift`` (m) and ``max_angle``
    (radians) of it. A cluster's pose is its best member's, or with ``average`` the
    vote-weighted mean of its members (rotation: the nearest rotation to the weighted
    sum, by SVD), as Drost et al. do. Returns up to ``top`` poses, most votes first.

    With ``spread`` (m) > 0 the ``top`` are spread over the scene: of the 10 · ``top``
    most voted, the clusters come first that no better one puts the model point
    ``centre`` (3,; default the model's origin) within ``spread`` of, then those with one better such neighbour, and
    so on (most votes first among equals). A well-seen object gathers hundreds of
    clusters of nearby poses, each with more votes than the one right pose of an object
    that few pairs see."""
    if not len(poses):
        return []
    order = np.argsort(-votes, kind="stable")
    poses, votes = poses[order], votes[order]
    rot, shift = poses[:, :3, :3], poses[:, :3, 3]
    # all neighbourhoods at once: trace(R_iᵀ R_j) = Σ R_i ∘ R_j
    cos_limit = 2 * np.cos(max_angle) + 1
    flat = rot.reshape(len(rot), 9)
    near = (flat @ flat.T > cos_limit) & (cdist(shift, shift) < max_shift)
    taken = np.zeros(len(poses), bool)
    label = np.full(len(poses), -1)
    leaders: list[int] = []
    for i in range(len(poses)):
        if taken[i]:
            continue
        member = near[i] & ~taken
        taken |= member
        label[member] = len(leaders)
        leaders.append(i)
        if len(leaders) >= (40 if spread > 0 else 4) * top:
            break
    n = len(leaders)
    ok = label >= 0
    lab, w = label[ok], votes[ok]
    total = np.bincount(lab, w, n)
    out = poses[leaders].copy()
    if average:
        # the vote-weighted sums of every cluster's rotations and shifts, one SVD each
        r_sum = np.stack([np.bincount(lab, w * rot[ok, a, b], n)
                          for a in range(3) for b in range(3)], 1).reshape(n, 3, 3)
        t_mean = np.stack([np.bincount(lab, w * shift[ok, a], n) for a in range(3)],
                          1) / total[:, None]
        u, _, vt = np.linalg.svd(r_sum)
        fix = np.ones((n, 3))
        fix[:, 2] = np.sign(np.linalg.det(u @ vt))
        several = np.bincount(lab, minlength=n) > 1
        out[several, :3, :3] = (u * fix[:, None, :] @ vt)[several]
        out[several, :3, 3] = t_mean[several]
    order = np.argsort(-total, kind="stable")
    if spread > 0:  # among the 10 · top most voted
        order = order[:10 * top]
        point = np.zeros(3) if centre is None else np.asarray(centre, float)
        at = out[order, :3, :3] @ point + out[order, :3, 3]
        pairs = cKDTree(at).query_pairs(spread, output_type="ndarray")
        better_near = np.bincount(pairs[:, 1], minlength=len(at))  # pairs are (i < j)
        order = order[np.lexsort((np.arange(len(order)), better_near))]
    return list(out[order[:top]])
