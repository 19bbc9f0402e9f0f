"""Point-pair-feature voting's accumulator (cells/recognition/ppf.py)."""

import numpy as np
from scipy.spatial import cKDTree

from cells.recognition import ppf


def test_the_vote_kernel_finds_the_peak_of_every_matching_table_entry_counted():
    """One pass over the scene pairs gives, per reference, the peak of the accumulator
    that expanding every pair into its table entries and counting them gives (the plain
    numpy reading of Drost et al.): its cell (the lowest among equals) and its votes,
    and the next peaks in order."""
    from cells.models.model import bin_part_models
    model = bin_part_models()[0]
    step = 0.08 * model.diameter
    sub = np.arange(0, len(model.points), 7)
    table = ppf.build_model(model.points[sub], model.normals[sub], step, np.radians(12),
                            np.radians(25))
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
    shuffle = np.random.default_rng(1).permutation(len(r_row))  # any pair order
    cells, votes = ppf._vote_peaks(r_row[shuffle], partner[shuffle], refs, scene, normals,
                                   s_align, table.starts, table.ref, table.alpha,
                                   table.dist_step, table.angle_step, table.dist_bins, nb,
                                   np.cos(table.min_normal_angle), bins, len(table.points),
                                   3)
    # the reference: every pair expanded into its matching entries, then counted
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
                           minlength=len(refs) * width).reshape(len(refs), width)
    assert expected.sum() > 1000  # the scene is the model: many votes
    assert (cells[:, 0] == expected.argmax(1)).all()
    ranked = -np.sort(-expected, axis=1)[:, :3]
    assert (votes == ranked).all()
    assert (np.take_along_axis(expected, cells, 1) == votes).all()
    assert (cells[:, 1] != cells[:, 0]).all()


def test_voting_on_threads_gives_the_same_candidates_in_the_same_order():
    from cells.models.model import bin_part_models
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
