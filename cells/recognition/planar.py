"""Pose hypotheses of flat-lying parts from their one visible face.

A flat part lying on the bin floor or on another part's face shows the sensor one plane:
its sides are a few millimetres tall, removed with the floor or blurred into the face's
normals. Point-pair voting leaves pairs of near-parallel normals out (they match every
face alike), so such a part gets no votes at all — the most visible parts of a bin were
the ones most often missed. Here the face itself gives the pose: the scene is cut into
planar patches, each model into its planar faces (the same region growing on both), and
a patch as large as a face — one seen whole — poses the model with that face's normal on
the patch's normal, its centroid on the patch's centroid and its principal in-plane axis
along the patch's (both signs; four turns when the face's axes are nearly equal). The
poses join the voting's clusters for screening and refinement: centroids of faces cut by
the normals' blur at their edges are a few millimetres off, which ICP takes up.

This is the planar-patch route to the poses of planar industrial parts, as the boundary
features of Choi et al. ("Voting-based pose estimation for robotic assembly using a 3D
sensor", ICRA 2012) are the voting route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Patch:
    """A planar region of points: centroid (3,) m, unit normal (3,), in-plane principal
    axes (2, 3) (largest spread first) and the spreads along them (2,) m (standard
    deviations), and its point count."""

    centroid: np.ndarray
    normal: np.ndarray
    axes: np.ndarray
    spreads: np.ndarray
    size: int


def planar_patches(points: np.ndarray, normals: np.ndarray, radius: float,
                   max_angle: float = 10.0, min_points: int = 40,
                   max_offset: float = 0.002) -> list[Patch]:
    """Planar patches of points (N, 3) m with unit normals (N, 3): connected regions of
    neighbours within ``radius`` (m) whose normals differ by less than ``max_angle``
    degrees, each cut to its dominant plane — the points with a normal within
    ``max_angle`` of the region's median normal and within ``max_offset`` (m) of the
    plane fitted to them — and kept when that leaves ``min_points``. A patch's normal
    points as its points' normals do."""
    if len(points) < min_points:
        return []
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    same = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]) > \
        np.cos(np.radians(max_angle))
    pairs = pairs[same]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(points), len(points)))
    _, label = connected_components(graph, directed=False)
    regions = np.split(np.argsort(label, kind="stable"), np.cumsum(np.bincount(label))[:-1])
    out = []
    cos_limit = np.cos(np.radians(max_angle))
    for idx in regions:
        if len(idx) < min_points:
            continue
        # neighbour by neighbour the region can creep round a bend: keep the points of
        # its dominant plane (the median normal's), in the plane fitted to them
        n = np.median(normals[idx], axis=0)
        idx = idx[normals[idx] @ n > cos_limit * np.linalg.norm(n)]
        if len(idx) < min_points:
            continue
        centroid = points[idx].mean(axis=0)
        _, _, vt = np.linalg.svd(points[idx] - centroid, full_matrices=False)
        idx = idx[np.abs((points[idx] - centroid) @ vt[2]) < max_offset]
        if len(idx) < min_points:
            continue
        p = points[idx]
        centroid = p.mean(axis=0)
        _, s, vt = np.linalg.svd(p - centroid, full_matrices=False)
        normal = vt[2] if vt[2] @ n >= 0 else -vt[2]
        spreads = s / np.sqrt(len(p))
        out.append(Patch(centroid, normal, vt[:2], spreads[:2], len(idx)))
    return out


def flat_hypotheses(faces: list[Patch], patches: list[Patch], min_ratio: float = 0.6,
                    max_ratio: float = 1.25, round_ratio: float = 1.2) -> np.ndarray:
    """(K, 4, 4) poses model → camera that lay a model face (model frame, outward normal)
    on each scene patch that shows it whole — spans ``min_ratio`` to ``max_ratio`` of the
    face along both principal axes — the patch's normal turned towards the camera (at
    the origin). Two turns per match (the principal axis' two signs), four when the
    face's spreads differ by less than ``round_ratio``."""
    if not faces or not patches:
        return np.zeros((0, 4, 4))
    centre = np.array([p.centroid for p in patches])
    normal = np.array([p.normal for p in patches])
    normal *= np.where(np.einsum("ij,ij->i", normal, centre) < 0, 1.0, -1.0)[:, None]
    axis = np.array([p.axes[0] for p in patches])
    spreads = np.array([f.spreads for f in faces])
    ratios = np.array([p.spreads for p in patches])[:, None] / \
        np.maximum(spreads, 1e-9)[None]
    pi, fj = np.nonzero(((ratios >= min_ratio) & (ratios <= max_ratio)).all(axis=2))
    if not len(pi):
        return np.zeros((0, 4, 4))
    turns = np.where(spreads[:, 0] < round_ratio * spreads[:, 1], 4, 2)[fj]
    row = np.repeat(np.arange(len(pi)), turns)
    turn = (np.arange(len(row)) - np.repeat(np.cumsum(turns) - turns, turns)) * \
        (2 * np.pi / turns[row])
    pi, fj = pi[row], fj[row]
    # model frame (face axis 0, axis 1, normal) onto scene frame (patch axis 0 turned,
    # normal × that, normal): right-handed both
    f_axis = np.array([f.axes[0] for f in faces])
    f_normal = np.array([f.normal for f in faces])
    model_frame = np.stack([f_axis, np.cross(f_normal, f_axis), f_normal], axis=-1)
    a = np.cos(turn)[:, None] * axis[pi] + \
        np.sin(turn)[:, None] * np.cross(normal[pi], axis[pi])
    scene_frame = np.stack([a, np.cross(normal[pi], a), normal[pi]], axis=-1)
    out = np.tile(np.eye(4), (len(row), 1, 1))
    out[:, :3, :3] = scene_frame @ model_frame[fj].transpose(0, 2, 1)
    f_centre = np.array([f.centroid for f in faces])
    out[:, :3, 3] = centre[pi] - np.einsum("kij,kj->ki", out[:, :3, :3], f_centre[fj])
    return out
