"""Point-pair-feature voting's accumulator (cells/recognition/ppf.py)."""

import numpy as np
from scipy.spatial import cKDTree

from cells.recognition import ppf


def _kernel_and_expanded_count(max_entries: int, peaks: int
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, object]:
    """The kernel's (cells, votes) of a noisy copy of a part seen as the scene, and the
    accumulator that expanding every scene pair into its matching table entries and
    summing their weights gives (the plain numpy reading of Drost et al.)."""
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[0]
    step = 0.08 * model.diameter
    sub = np.arange(0, len(model.points), 7)
    table = ppf.build_model(model.points[sub], model.normals[sub], step, np.radians(12),
                            np.radians(25), max_entries)
    rng = np.random.default_rng(0)
    scene = model.points[::5] + rng.normal(0, 0.001, (len(model.points[::5]), 3))
    normals = model.normals[::5]
    refs = np.arange(0, len(scene), 4)
    bins = 30
    pairs = cKDTree(scene[refs]).sparse_distance_matrix(cKDTree(scene), model.diameter,
                                                        output_type="ndarray")
    r_row, partner = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    s_align = ppf._align(scene[refs], normals[refs])
    width = len(table.points) * bins
    nb = ppf._angle_bins(table.angle_step)
    # the pairs grouped by reference, in any order within each
    shuffle = np.random.default_rng(1).permutation(len(r_row))
    grouped = shuffle[np.argsort(r_row[shuffle], kind="stable")]
    first = np.concatenate([[0], np.cumsum(np.bincount(r_row, minlength=len(refs)))])
    row_start, alpha_bins = table.voting_entries(bins)
    cells, votes = ppf._vote_peaks(first, partner[grouped], refs, scene, normals,
                                   s_align, table.starts, row_start, alpha_bins,
                                   table.weight, table.dist_step,
                                   *ppf.angle_bin_table(table.angle_step),
                                   table.dist_bins, nb, np.cos(table.min_normal_angle),
                                   bins, len(table.points), peaks)
    ref_pt = refs[r_row]
    keep = (partner != ref_pt) & (np.einsum("ij,ij->i", normals[ref_pt], normals[partner])
                                  <= np.cos(table.min_normal_angle))
    r_row, partner, ref_pt = r_row[keep], partner[keep], ref_pt[keep]
    keys = ppf._key(*ppf._angles(scene[ref_pt], normals[ref_pt], scene[partner],
                                 normals[partner]),
                    table.dist_step, table.angle_step, table.dist_bins)
    lo, count = table.lookup(keys)
    rows = np.repeat(np.arange(len(r_row)), count)
    entry = np.repeat(lo, count) + np.arange(len(rows)) - np.repeat(np.cumsum(count) - count,
                                                                   count)
    a_s = ppf._alpha(s_align[r_row], scene[partner])
    alpha = table.alpha[entry] - a_s[rows]
    a_bin = np.floor((alpha + np.pi) / (2 * np.pi) * bins).astype(np.int64) % bins
    expected = np.bincount(r_row[rows] * width + table.ref[entry] * bins + a_bin,
                           weights=table.weight[entry],
                           minlength=len(refs) * width).reshape(len(refs), width)
    return cells, votes, expected, table


def test_the_vote_kernel_finds_the_peak_of_every_matching_table_entry_counted():
    """Per reference, the kernel's peaks are those of the expanded count: its cell (the
    lowest among equals) and its votes, and the next peaks in order."""
    cells, votes, expected, _ = _kernel_and_expanded_count(0, 3)
    assert expected.sum() > 1000  # the scene is the model: many votes
    assert (cells[:, 0] == expected.argmax(1)).all()
    ranked = -np.sort(-expected, axis=1)[:, :3]
    assert (votes == ranked).all()
    assert (np.take_along_axis(expected, cells, 1) == votes).all()
    assert (cells[:, 1] != cells[:, 0]).all()
    # one peak (the running best, no scan of the row): the same first peak
    one_cells, one_votes, _, _ = _kernel_and_expanded_count(0, 1)
    assert (one_cells[:, 0] == cells[:, 0]).all() and (one_votes[:, 0] == votes[:, 0]).all()


def test_a_thinned_table_keeps_the_votes_sum_of_its_crowded_keys():
    """Keys with more entries than asked keep that many, evenly spread and weighted: the
    table shrinks, each key's total weight is its original count, and the kernel sums
    the weights as the expanded count does."""
    cells, votes, expected, thin = _kernel_and_expanded_count(20, 1)
    full = ppf.build_model(thin.points, thin.normals, thin.dist_step, thin.angle_step,
                           thin.min_normal_angle)
    assert len(thin.keys) < 0.8 * len(full.keys)
    assert np.diff(thin.starts).max() == 20
    weight_per_key = np.bincount(thin.keys, weights=thin.weight, minlength=len(thin.starts) - 1)
    assert np.allclose(weight_per_key, np.diff(full.starts), rtol=1e-5)
    assert np.allclose(votes[:, 0], expected.max(1), rtol=1e-5)
    assert np.allclose(np.take_along_axis(expected, cells, 1)[:, 0], votes[:, 0], rtol=1e-5)


def test_voting_on_threads_gives_the_same_candidates_in_the_same_order():
    from cells.sim.parts import bin_part_models
    model = bin_part_models()[1]
    step = 0.08 * model.diameter
    table = ppf.build_model(model.points[::6], model.normals[::6], step, np.radians(12),
                            np.radians(25))
    refs = np.arange(0, len(model.points[::3]), 2)
    args = (table, model.points[::3], model.normals[::3], refs, model.diameter)
    alone = ppf.vote(*args, chunk=16, threads=1)
    spread = ppf.vote(*args, chunk=16, threads=3)
    assert len(refs) > 3 * 16 and len(alone[0]) == len(refs)
    assert np.array_equal(alone[0], spread[0]) and np.array_equal(alone[1], spread[1])


def test_the_pair_search_finds_every_point_in_reach_and_gates_by_colour():
    """The grid search's partners of each reference are the KD-tree's points within
    reach; with colours, those of unlike chromaticity are left out, unknown ones kept."""
    from cells.recognition.grid import build_grid
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.1, 0.1, (3000, 3)) * [2, 1.5, 0.5]
    refs = np.arange(0, len(points), 9)
    reach = 0.04
    tree = cKDTree(points)
    none = np.zeros((0, 3))
    first, partner = ppf._pairs_in_reach(points, refs, reach, *build_grid(points, reach),
                                         none, np.inf)
    for r, i in enumerate(refs):
        assert sorted(partner[first[r]:first[r + 1]]) == sorted(
            tree.query_ball_point(points[i], reach))
    chroma = rng.dirichlet([5, 5, 5], len(points))
    chroma[::7] = np.nan
    first, partner = ppf._pairs_in_reach(points, refs, reach, *build_grid(points, reach),
                                         chroma, 0.1)
    for r, i in enumerate(refs[:40]):
        near = np.array(tree.query_ball_point(points[i], reach))
        with np.errstate(invalid="ignore"):
            unlike = np.abs(chroma[near] - chroma[i]).sum(axis=1) > 0.1
        assert sorted(partner[first[r]:first[r + 1]]) == sorted(near[~unlike])


def _turned(angle: float, shift: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    pose[:3, 3] = shift
    return pose


def test_spread_clusters_give_a_weakly_voted_object_its_turn():
    """Twenty clusters of rival poses on a well-seen object (turned 30° apart, many votes
    each) outvote the one pose of an object few pairs see; ranked by votes the top five
    are all on the first, spread over the scene the second object's pose comes second."""
    strong = [_turned(np.radians(30 * k), np.array([0.0, 0, 0.5])) for k in range(12)]
    strong += [_turned(np.radians(30 * k), np.array([0.01, 0, 0.5])) for k in range(8)]
    weak = _turned(0.3, np.array([0.2, 0, 0.5]))
    poses = np.array([*strong, weak])
    votes = np.array([50.0 - k for k in range(20)] + [5.0])
    args = (poses, votes, 0.005, np.radians(15), 5)
    by_votes = ppf.cluster_poses(*args)
    assert not any(np.allclose(p, weak) for p in by_votes)
    spread = ppf.cluster_poses(*args, centre=np.zeros(3), spread=0.05)
    assert len(spread) == 5 and np.allclose(spread[0], strong[0])
    assert np.allclose(spread[1], weak)
    # after each place's best, the rest in order of votes
    assert [np.allclose(p, q) for p, q in zip(spread[2:], strong[1:4])] == [True] * 3


def test_the_angle_bin_lookup_is_arccos_floored():
    """The voting's arccos-free angle bins equal floor(arccos(c) / step) on cosines
    everywhere in [-1, 1], the bin edges' cosines and their neighbours included."""
    for degrees in (5.0, 12.0, 30.0):
        step = np.radians(degrees)
        lut, edges = ppf.angle_bin_table(step)
        c = np.concatenate([np.linspace(-1, 1, 200_001), edges[edges >= -1],
                            np.nextafter(edges, 2)[edges < 1],
                            np.nextafter(edges, -2)[edges > -1]])
        c = np.clip(c, -1, 1)
        got = np.array([ppf._angle_bin(x, lut, edges) for x in c])
        want = np.floor(np.arccos(c) / step).astype(np.int64)
        assert (np.abs(got - want) <= 1).all()
        # they differ only where arccos' rounding and the edge's cosine disagree
        off = got != want
        near_edge = np.abs(c[:, None] - edges[None]).min(axis=1) < 1e-12
        assert (near_edge[off]).all() and off.sum() < 50
