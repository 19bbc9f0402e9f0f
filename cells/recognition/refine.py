"""Refining pose hypotheses: ICP of a posed model to the scene near it, then the
verification score again (``verify.py``). Shared by the descriptor pipeline's
EstimatePoses and the PPF pipeline's RefinePoses."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from cells.recognition.grid import PointGrid
from cells.recognition.verify import Hypothesis, score_hypothesis

SELF_OCCLUSION_DOC = ("Leave out of the score the model points the posed model hides "
                      "itself (a z-buffer of its own points): a concave part cannot show "
                      "them.")


def refine_pose(model: Any, pose: np.ndarray, scene: np.ndarray, tree: cKDTree,
                distance: float, iterations: int, stride: int = 1) -> np.ndarray:
    """Point-to-point ICP of the model's camera-facing points (every ``stride``-th) to
    the scene points (N, 3) within 0.75 diameters of the posed model's centre, with the
    correspondence distance shrinking (d, d/2, 0.3 d, metres) so a neighbouring part
    cannot pull the pose over (``grid_icp.icp_stages``). Facing points only: the far
    side of a thin part, never seen, would otherwise be pulled onto the near side.
    (Point-to-plane slid along the flat faces of parts onto their neighbours in tests.)"""
    from cells.recognition.grid_icp import icp_stages
    near = tree.query_ball_point(pose[:3, :3] @ model.points.mean(axis=0) + pose[:3, 3],
                                 model.diameter * 0.75)
    if len(near) < 10:
        return pose
    return icp_stages(model.points, model.normals, scene[near], pose,
                      (distance, distance / 2, distance * 0.3), iterations, stride)


def refined_hypotheses(coarse: list[Hypothesis], models: Any, scene: np.ndarray,
                       scene_normals: np.ndarray | None, tree: cKDTree,
                       depth: np.ndarray | None, intrinsics: Any, p: Any,
                       clutter_from: float, threads: int = 1) -> list[Hypothesis]:
    """Each coarse hypothesis refined by ICP (``p.icp_iterations``, ``p.icp_distance``,
    ``p.icp_stride``) and scored again at the verification distance ``p.inlier`` (with
    ``p.conflict_weight``, ``p.self_occlusion``, and the clutter cue ``p.clutter_weight``
    from the score ``clutter_from``), new hypotheses in order, on ``threads`` threads
    (the numba ICP and verification release the GIL)."""
    from cells.parallel import thread_map
    grid = PointGrid(scene, p.inlier)  # searched by every hypothesis' verification
    if depth is not None:
        depth = np.ascontiguousarray(depth, np.float64)  # (once, not per hypothesis)

    def one(h: Hypothesis) -> Hypothesis:
        model = models.by_name(h.model)
        pose = h.pose
        if p.icp_iterations:
            pose = refine_pose(model, pose, scene, tree, p.icp_distance, p.icp_iterations,
                               p.icp_stride)
        return score_hypothesis(
            Hypothesis(h.model, pose), model.points, model.normals, grid, depth,
            intrinsics, p.inlier, p.conflict_weight, scene_normals, p.clutter_weight,
            clutter_from=clutter_from, self_occlusion=p.self_occlusion)
    return thread_map(one, coarse, threads)
