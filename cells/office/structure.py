"""Structure removal: the floor by gravity, walls as large vertical planes.

The floor is the plane whose normal is within ``max_angle`` of "up" and which lies at the
world's z = 0 (from the sensor pose); without a pose it is the largest plane whose normal
is near the image's up, and the camera-to-world transform is then derived from it. Walls
are planar regions whose normal is horizontal and which are large — tall and wide — not a
fixed share of the points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cells.segmentation.range_planes import PlaneSegment, PlaneSegments


@dataclass(eq=False)
class Structure:
    """What is room, not furniture, in one organized cloud.

    to_world : (4, 4) camera-to-world transform (z up, floor at z = 0), metres.
    known : whether it came from the sensor pose (else from the floor plane).
    floor, walls : bool masks of the leading shape. rest : valid points that are neither
    (and are above ``clearance`` over the floor).
    """

    to_world: np.ndarray
    known: bool
    floor: np.ndarray
    walls: np.ndarray
    rest: np.ndarray
    wall_planes: list[PlaneSegment]

    def heights(self, points: np.ndarray) -> np.ndarray:
        """World height (m) of camera-frame points (..., 3)."""
        r = self.to_world[2, :3].astype(np.float32)
        return points @ r + np.float32(self.to_world[2, 3])

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import image_preview
        img = np.zeros(self.rest.shape, np.uint32)
        img[self.floor], img[self.walls], img[self.rest] = 1, 2, 3
        return {"title": "floor 1, walls 2, rest 3", **image_preview(img, "labels")}


def frame_from_floor(normal: np.ndarray, offset: float) -> np.ndarray:
    """Camera-to-world transform putting the plane ``n·p + d = 0`` at z = 0, z along n.

    The world x axis is the camera's x projected onto the floor (yaw is unknown)."""
    up = normal / np.linalg.norm(normal)
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    rot = np.vstack([x, y, up])  # rows: world axes in camera coordinates
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = [0.0, 0.0, offset]  # height of the camera origin = n·0 + d
    return t


def remove_structure(points: np.ndarray, planes: PlaneSegments, pose: np.ndarray | None,
                     default_up: np.ndarray, max_angle_deg: float = 10.0,
                     floor_tolerance: float = 0.05, clearance: float = 0.03,
                     wall_height: float = 1.0, wall_width: float = 1.0,
                     wall_tolerance: float = 0.04) -> Structure:
    """Split an organized cloud (H, W, 3) into floor, walls and the rest (see module doc)."""
    shape = points.shape[:-1]
    flat = points.reshape(-1, 3)
    valid = np.isfinite(flat).all(axis=1)
    cos_max = np.cos(np.deg2rad(max_angle_deg))
    known = pose is not None
    if known:
        to_world = np.asarray(pose, np.float64)
    else:
        up = np.asarray(default_up, np.float64)
        up /= np.linalg.norm(up)
        floor_plane = next((s for s in planes.planes if s.normal @ up > np.cos(
            np.deg2rad(30.0))), None)
        if floor_plane is None:
            to_world = frame_from_floor(up, 1.0)  # a guess: camera 1 m above the floor
        else:
            to_world = frame_from_floor(floor_plane.normal, floor_plane.offset)
    up_cam = to_world[2, :3]
    heights = np.full(len(flat), np.nan, np.float32)
    heights[valid] = flat[valid] @ up_cam.astype(np.float32) + np.float32(to_world[2, 3])
    floor = np.zeros(len(flat), bool)
    walls = np.zeros(len(flat), bool)
    wall_planes = []
    for seg in planes.planes:
        cos_up = abs(float(seg.normal @ up_cam))
        h = heights[seg.pixels]
        if cos_up > cos_max and abs(float(np.median(h))) < floor_tolerance:
            floor[seg.pixels] = True
        elif cos_up < np.sin(np.deg2rad(max_angle_deg)):
            q = flat[seg.pixels]
            horizontal = q - np.outer(q @ up_cam, up_cam)
            along = np.cross(up_cam, seg.normal)
            along /= np.linalg.norm(along)
            if (np.ptp(h) >= wall_height
                    and np.ptp(horizontal @ along) >= wall_width):
                wall_planes.append(seg)
                with np.errstate(invalid="ignore"):
                    behind = flat @ seg.normal.astype(np.float32) + np.float32(seg.offset) \
                        < wall_tolerance
                walls |= behind & valid
    with np.errstate(invalid="ignore"):
        floor |= valid & (heights < clearance)
    walls &= ~floor
    rest = valid & ~floor & ~walls
    return Structure(to_world, known, floor.reshape(shape), walls.reshape(shape),
                     rest.reshape(shape), wall_planes)
