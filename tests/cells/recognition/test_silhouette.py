"""Silhouette cues of posed models against a depth image (cells/recognition/silhouette.py)."""

import numpy as np

from cells.recognition.silhouette import CUES, silhouette_cues
from cells.types import Intrinsics

K = Intrinsics(640, 480, 580.0, 580.0, 319.5, 239.5)
CUE = {name: i for i, name in enumerate(CUES)}


def _plate(half_x, half_y, step=0.0015):
    """Points (N, 3) and camera-facing normals of a flat plate in z = 0, m."""
    gx = np.arange(-half_x, half_x + 1e-9, step)
    gy = np.arange(-half_y, half_y + 1e-9, step)
    xy = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
    return np.column_stack([xy, np.zeros(len(xy))]), np.tile([0.0, 0, -1], (len(xy), 1))


def _depth(surfaces):
    """The depth image (m) of axis-aligned rectangles facing the camera, nearest wins:
    surfaces are (x0, x1, y0, y1, z); NaN where none is."""
    v, u = np.mgrid[0:K.height, 0:K.width]
    rx, ry = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    depth = np.full((K.height, K.width), np.inf)
    for x0, x1, y0, y1, z in surfaces:
        inside = (rx * z >= x0) & (rx * z <= x1) & (ry * z >= y0) & (ry * z <= y1)
        depth[inside] = np.minimum(depth[inside], z)
    depth[np.isinf(depth)] = np.nan
    return depth


def _at(z, x=0.0):
    pose = np.eye(4)
    pose[:3, 3] = [x, 0, z]
    return pose


def test_a_part_standing_out_of_the_floor_ends_at_its_outline():
    points, normals = _plate(0.03, 0.02)
    depth = _depth([(-0.03, 0.03, -0.02, 0.02, 0.98), (-1, 1, -1, 1, 1.0)])
    cues = silhouette_cues(points, normals, _at(0.98), depth, K)
    assert cues[CUE["silhouette pixels"]] > 500
    assert cues[CUE["pixels explained"]] > 0.9
    assert cues[CUE["outline at a jump"]] > 0.9
    assert cues[CUE["outline continued"]] < 0.1
    assert cues[CUE["explained residual (m)"]] < 0.001


def test_a_part_posed_on_a_larger_face_has_the_face_going_on_past_its_outline():
    """The failure the cues are for: every model point is explained by the big face."""
    points, normals = _plate(0.03, 0.02)
    depth = _depth([(-0.1, 0.1, -0.08, 0.08, 0.98), (-1, 1, -1, 1, 1.0)])
    cues = silhouette_cues(points, normals, _at(0.98), depth, K)
    assert cues[CUE["pixels explained"]] > 0.9
    assert cues[CUE["outline continued"]] > 0.9
    assert cues[CUE["outline at a jump"]] < 0.1


def test_the_sensor_seeing_through_or_past_a_pose_shows_inside_the_silhouette():
    points, normals = _plate(0.03, 0.02)
    depth = _depth([(-0.03, 0.03, -0.02, 0.02, 0.98), (-1, 1, -1, 1, 1.0)])
    through = silhouette_cues(points, normals, _at(0.95), depth, K)  # 3 cm in front
    assert through[CUE["pixels seen through"]] > 0.9
    behind = silhouette_cues(points, normals, _at(1.01), depth, K)  # under the floor
    assert behind[CUE["pixels hidden"]] > 0.9
    aside = silhouette_cues(points, normals, _at(0.98, x=0.03), depth, K)  # half off
    assert 0.3 < aside[CUE["pixels explained"]] < 0.7


def test_pixels_without_depth_and_poses_facing_away():
    points, normals = _plate(0.03, 0.02)
    empty = np.full((K.height, K.width), np.nan)
    cues = silhouette_cues(points, normals, _at(0.98), empty, K)
    assert cues[CUE["pixels without depth"]] == 1.0
    assert cues[CUE["outline at a jump"]] == 1.0  # nothing beyond the edge: it ends
    turned = np.diag([1.0, -1, -1, 1])  # the plate's normals now point away
    turned[2, 3] = 0.98
    assert not silhouette_cues(points, normals, turned, empty, K).any()


def test_a_pose_at_the_camera_or_out_of_view_gives_cues_of_what_is_in_the_image():
    """A wild hypothesis (a part 1 mm before the lens spans millions of pixels) must not
    build a silhouette beyond the image."""
    points, normals = _plate(0.03, 0.02)
    depth = _depth([(-1, 1, -1, 1, 1.0)])
    at_lens = silhouette_cues(points, normals, _at(0.002), depth, K)
    assert at_lens[CUE["silhouette pixels"]] <= K.width * K.height
    assert not silhouette_cues(points, normals, _at(1.0, x=5.0), depth, K).any()
    half_out = silhouette_cues(points, normals, _at(1.0, x=-0.55), depth, K)
    assert 0 < half_out[CUE["silhouette pixels"]] < silhouette_cues(
        points, normals, _at(1.0), depth, K)[CUE["silhouette pixels"]]
