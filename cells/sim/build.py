"""Pieces every scene family is built from: colours, objects, a room, a table's parts.

Shared by the table-top, bin and occlusion families (:mod:`cells.sim.families`) and the
office ones (:mod:`cells.sim.office`); metres, z up, floor at z = 0.
"""

from __future__ import annotations

import numpy as np

from cells.sim.scene import (
    Camera,
    Part,
    SceneObject,
    box_part,
    cylinder_part,
    sphere_part,
    translation,
)

PALETTE = [(0.85, 0.2, 0.2), (0.2, 0.6, 0.85), (0.95, 0.75, 0.2), (0.3, 0.75, 0.35),
           (0.7, 0.35, 0.8), (0.95, 0.5, 0.15), (0.2, 0.8, 0.75), (0.9, 0.9, 0.85),
           (0.45, 0.3, 0.2), (0.6, 0.6, 0.65)]


def _color(rng: np.random.Generator) -> list[float]:
    base = np.asarray(PALETTE[rng.integers(len(PALETTE))])
    return np.clip(base + rng.normal(0, 0.05, 3), 0, 1).tolist()


def _obj(name: str, parts: list[Part], pose: np.ndarray, color: list[float],
         role: str = "object", model: str = "", category: str = "") -> SceneObject:
    return SceneObject(name=name, role=role, model=model or name, category=category,
                       parts=parts, pose=pose.tolist(), color=color)


def _room(width: float = 8.0, depth: float = 8.0, walls: bool = True,
          floor_role: str = "background") -> list[SceneObject]:
    objs = [_obj("floor", [box_part(width, depth, 0.02)], translation(0, 0, -0.01),
                 [0.55, 0.5, 0.45], floor_role, "floor", "floor")]
    if walls:
        objs.append(_obj("wall_back", [box_part(width, 0.1, 2.5)],
                         translation(0, depth / 2, 1.25), [0.85, 0.85, 0.8], "background",
                         "wall", "wall"))
        objs.append(_obj("wall_left", [box_part(0.1, depth, 2.5)],
                         translation(-width / 2, 0, 1.25), [0.8, 0.82, 0.85], "background",
                         "wall", "wall"))
    return objs


def _table_parts(length: float, width: float, height: float, pedestal: bool,
                 top: float = 0.03) -> tuple[Part, list[Part]]:
    top_part = box_part(length, width, top, (0, 0, height - top / 2))
    if pedestal:
        legs = [cylinder_part(0.05, height - top, (0, 0, (height - top) / 2)),
                cylinder_part(0.25, 0.03, (0, 0, 0.015))]
    else:
        leg, inset = 0.04, 0.05
        legs = [box_part(leg, leg, height - top,
                         (sx * (length / 2 - inset), sy * (width / 2 - inset),
                          (height - top) / 2))
                for sx in (-1, 1) for sy in (-1, 1)]
    return top_part, legs


def _table_room(length: float, width: float, height: float) -> list[SceneObject]:
    """The room and a four-legged table in it (its top the support), metres."""
    top, legs = _table_parts(length, width, height, pedestal=False)
    return [*_room(),
            _obj("table", [top], np.eye(4), [0.62, 0.45, 0.3], "support", "table_top",
                 "table"),
            _obj("table_legs", legs, np.eye(4), [0.4, 0.3, 0.2], "background",
                 "table_legs", "table")]


def _tabletop_object(rng: np.random.Generator) -> tuple[list[Part], float, str, str]:
    """Parts (bottom at z = 0), footprint radius, model id, category."""
    kind = rng.choice(["box", "box", "cylinder", "cylinder", "sphere", "stacked", "bottle"])
    if kind == "box":
        sx, sy, sz = rng.uniform(0.05, 0.16), rng.uniform(0.05, 0.14), rng.uniform(0.04, 0.2)
        return [box_part(sx, sy, sz, (0, 0, sz / 2))], np.hypot(sx, sy) / 2, "box", "box"
    if kind == "cylinder":
        r, h = rng.uniform(0.03, 0.06), rng.uniform(0.06, 0.22)
        return [cylinder_part(r, h, (0, 0, h / 2))], r, "cylinder", "cylinder"
    if kind == "sphere":
        r = rng.uniform(0.03, 0.06)
        return [sphere_part(r, (0, 0, r))], r, "sphere", "sphere"
    if kind == "stacked":  # a box with a smaller box on it: two objects (see below)
        a = rng.uniform(0.08, 0.14, 3) * (1, 1, 0.6)
        return [box_part(*a, (0, 0, a[2] / 2))], np.hypot(a[0], a[1]) / 2, "box", "stacked"
    r, h = rng.uniform(0.03, 0.045), rng.uniform(0.10, 0.18)  # a capsule-topped bottle
    return ([cylinder_part(r, h, (0, 0, h / 2)), sphere_part(r, (0, 0, h))], r, "bottle",
            "composite")


def _in_view(camera: Camera, point: np.ndarray, margin: int = 24) -> bool:
    """Whether a world point projects inside the image, ``margin`` px from its border."""
    k = camera.intrinsics
    cam = np.linalg.inv(camera.matrix) @ np.append(point, 1.0)
    if cam[2] <= 0.1:
        return False
    u, v = k.fx * cam[0] / cam[2] + k.cx, k.fy * cam[1] / cam[2] + k.cy
    return margin <= u < k.width - margin and margin <= v < k.height - margin


def fits_on_table(xy: np.ndarray, radius: float, half: np.ndarray,
                  placed: list[tuple[np.ndarray, float]], camera: Camera, height: float
                  ) -> bool:
    """Whether a footprint (centre ``xy``, ``radius``, metres) lies on a table top of
    half-extents ``half`` at ``height``, 1 cm in from its edge, overlaps none of the
    ``placed`` (centre, radius) footprints, and is wholly in the camera's view."""
    if np.any(np.abs(xy) > np.asarray(half) - radius - 0.01):
        return False
    if any(np.linalg.norm(xy - c) < r + radius - 1e-6 for c, r in placed):
        return False
    return all(_in_view(camera, np.array([xy[0] + dx, xy[1] + dy, height]))
               for dx in (-radius, radius) for dy in (-radius, radius))
