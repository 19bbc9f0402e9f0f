"""Office scenes: furniture as offices have it, seen by a robot's Kinect.

Furniture kinds (``model`` of each object; ``category`` table, chair or stool):

- tables: ``table_legs`` (four legs), ``table_pedestal`` (a square top on a column),
  ``table_round`` (a disc on a column or three or four legs), ``desk`` (a drawer cabinet
  under one end, legs or a side panel at the other);
- chairs: ``chair`` (four legs, the back upright or tilted), ``swivel_chair`` (a seat and a
  tilted back on one central column over a five-star base with casters, armrests on some),
  ``armchair`` (an upholstered block with arms and a thick back);
- ``stool`` (a round seat on legs or a column, no back).

``office``: a TurtleBot-height Kinect (0.40–0.50 m) looking ahead — the family choices are
made on. ``office_wide``, for evaluation only: the same furniture seen from 0.3–1.4 m, aimed
at it give or take 8° (pitched −5–35°) and rolled ±10°, dark surfaces that return little
infrared and glossy ones that glare, 0.8–1.3× the error model's noise, and distractor
clutter (waste bins, plants, bags, lamps, boxes). ``office_tour``: a closed office the
camera drives round. Metres, radians, z up.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cells.sim.build import _color, _obj, _room, _table_parts
from cells.sim.finishes import random_finish
from cells.sim.scene import (
    Camera,
    Part,
    Scene,
    SceneObject,
    box_part,
    cylinder_part,
    look_at,
    rot_z,
    sphere_part,
    translation,
)

TABLE_KINDS = ("table_legs", "table_pedestal", "table_round", "desk")
CHAIR_KINDS = ("chair", "swivel_chair", "armchair")
WIDE_NOISE = (0.8, 1.3)  # office_wide's sensor noise, times the error model's


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[1:3, 1:3] = [[c, -s], [s, c]]
    return t


def _turned(part: Part, pose: np.ndarray) -> Part:
    """``part`` moved by ``pose`` (4×4, applied after its own offset)."""
    return Part(kind=part.kind, size=part.size,
                offset=(pose @ np.asarray(part.offset)).tolist())


# -- chairs and stools ----------------------------------------------------------------------

def four_leg_chair(rng: np.random.Generator, tilt: bool = True) -> list[Part]:
    """A seat at 0.42–0.48 m on four legs, its back upright or (``tilt``, half of them)
    tilted back up to 15°."""
    seat_h, seat = rng.uniform(0.42, 0.48), rng.uniform(0.40, 0.48)
    leg = 0.03
    parts = [box_part(seat, seat, 0.04, (0, 0, seat_h))]
    parts += [box_part(leg, leg, seat_h - 0.02, (sx * (seat / 2 - leg), sy * (seat / 2 - leg),
                                                 (seat_h - 0.02) / 2))
              for sx in (-1, 1) for sy in (-1, 1)]
    back_h = rng.uniform(0.35, 0.5)
    lean = float(rng.choice([0.0, rng.uniform(0.05, 0.26)])) if tilt else 0.0
    back = box_part(seat, 0.03, back_h, (0, 0, back_h / 2))
    parts.append(_turned(back, translation(0, seat / 2 - 0.015, seat_h) @ _rot_x(lean)))
    return parts


def swivel_chair(rng: np.random.Generator) -> list[Part]:
    """An office chair: a cushioned seat (top 0.44–0.54 m) on a central gas column, a
    five-star base of arms 0.27–0.34 m long on casters, a back tilted 5–20° held by a
    bar from the seat's rear, armrests on half of them. The back is at +y."""
    seat_top, width, depth = rng.uniform(0.44, 0.54), rng.uniform(0.44, 0.52), \
        rng.uniform(0.42, 0.5)
    cushion = rng.uniform(0.06, 0.09)
    caster, arm_h = 0.025, rng.uniform(0.03, 0.045)
    base_z = 2 * caster + arm_h / 2
    column_r = rng.uniform(0.022, 0.035)
    column_h = seat_top - cushion - (base_z + arm_h / 2)
    parts = [box_part(width, depth, cushion, (0, 0, seat_top - cushion / 2)),
             cylinder_part(column_r, column_h, (0, 0, base_z + arm_h / 2 + column_h / 2))]
    reach, phase = rng.uniform(0.27, 0.34), rng.uniform(0, 2 * np.pi / 5)
    for k in range(5):
        ang = phase + 2 * np.pi * k / 5
        arm = box_part(reach, 0.045, arm_h, (reach / 2, 0, 0))
        parts.append(_turned(arm, translation(0, 0, base_z) @ rot_z(ang)))
        parts.append(sphere_part(caster, (reach * np.cos(ang) * 0.95,
                                          reach * np.sin(ang) * 0.95, caster)))
    gap, back_h, tilt = rng.uniform(0.04, 0.12), rng.uniform(0.4, 0.6), rng.uniform(0.09, 0.35)
    thick = rng.uniform(0.04, 0.07)
    hinge = translation(0, depth / 2 - thick / 2, seat_top) @ _rot_x(tilt)
    parts.append(_turned(box_part(width * rng.uniform(0.85, 1.0), thick, back_h,
                                  (0, 0, gap + back_h / 2)), hinge))
    parts.append(_turned(box_part(0.06, 0.02, gap + 0.08, (0, thick / 2, (gap + 0.08) / 2)),
                         hinge))
    if rng.random() < 0.5:  # armrests: a post and a pad on each side
        rise = rng.uniform(0.18, 0.24)
        for sx in (-1, 1):
            x = sx * (width / 2 + 0.02)
            parts.append(box_part(0.03, 0.04, rise, (x, 0, seat_top + rise / 2 - 0.02)))
            parts.append(box_part(0.06, depth * 0.6, 0.03, (x, -0.02, seat_top + rise)))
    return parts


def armchair(rng: np.random.Generator) -> list[Part]:
    """An upholstered armchair: a block from 0.08–0.12 m to the seat (0.40–0.46 m) on
    four short feet, arms 0.12–0.18 m wide reaching 0.58–0.68 m, a thick back up to
    0.75–0.92 m, slightly tilted. The back is at +y."""
    width, depth = rng.uniform(0.68, 0.85), rng.uniform(0.68, 0.85)
    feet, seat_top = rng.uniform(0.08, 0.12), rng.uniform(0.40, 0.46)
    arm_w, arm_top = rng.uniform(0.12, 0.18), rng.uniform(0.58, 0.68)
    back_t, back_top = rng.uniform(0.15, 0.22), rng.uniform(0.75, 0.92)
    inner = width - 2 * arm_w
    parts = [box_part(inner, depth - back_t, seat_top - feet,
                      (0, -back_t / 2, feet + (seat_top - feet) / 2))]
    for sx in (-1, 1):
        parts.append(box_part(arm_w, depth, arm_top - feet,
                              (sx * (width - arm_w) / 2, 0, feet + (arm_top - feet) / 2)))
        for sy in (-1, 1):
            parts.append(cylinder_part(0.025, feet, (sx * (width / 2 - 0.06),
                                                     sy * (depth / 2 - 0.06), feet / 2)))
    tilt = rng.uniform(0.0, 0.15)
    back = box_part(inner, back_t, back_top - feet, (0, 0, (back_top - feet) / 2))
    parts.append(_turned(back, translation(0, (depth - back_t) / 2, feet) @ _rot_x(tilt)))
    return parts


def stool(rng: np.random.Generator) -> list[Part]:
    """A round seat (radius 0.15–0.2 m, top 0.45–0.66 m: not a bar stool, which stands
    as high as a table) on three or four legs or on a column over a disc base; no
    back."""
    r, top, thick = rng.uniform(0.15, 0.2), rng.uniform(0.45, 0.66), rng.uniform(0.04, 0.06)
    parts = [cylinder_part(r, thick, (0, 0, top - thick / 2))]
    below = top - thick
    if rng.random() < 0.5:
        n, phase = int(rng.choice([3, 4])), rng.uniform(0, np.pi)
        for k in range(n):
            a = phase + 2 * np.pi * k / n
            parts.append(cylinder_part(0.015, below, (0.7 * r * np.cos(a),
                                                      0.7 * r * np.sin(a), below / 2)))
    else:
        parts += [cylinder_part(0.03, below - 0.02, (0, 0, 0.02 + (below - 0.02) / 2)),
                  cylinder_part(rng.uniform(0.17, 0.24), 0.02, (0, 0, 0.01))]
    return parts


CHAIRS: dict[str, Callable[[np.random.Generator], list[Part]]] = {
    "chair": four_leg_chair, "swivel_chair": swivel_chair, "armchair": armchair}
CHAIR_ODDS = {"chair": 0.3, "swivel_chair": 0.5, "armchair": 0.2}


# -- tables ---------------------------------------------------------------------------------

def round_table(rng: np.random.Generator) -> list[Part]:
    """A disc top (radius 0.4–0.6 m) at 0.70–0.76 m on a column and a disc base, or on
    three or four legs."""
    r, height, top = rng.uniform(0.4, 0.6), rng.uniform(0.70, 0.76), 0.03
    parts = [cylinder_part(r, top, (0, 0, height - top / 2))]
    below = height - top
    if rng.random() < 0.5:
        parts += [cylinder_part(rng.uniform(0.04, 0.06), below, (0, 0, below / 2)),
                  cylinder_part(rng.uniform(0.22, 0.3), 0.03, (0, 0, 0.015))]
    else:
        n, phase = int(rng.choice([3, 4])), rng.uniform(0, np.pi)
        for k in range(n):
            a = phase + 2 * np.pi * k / n
            parts.append(cylinder_part(0.025, below, ((r - 0.08) * np.cos(a),
                                                      (r - 0.08) * np.sin(a), below / 2)))
    return parts


def desk(rng: np.random.Generator) -> list[Part]:
    """A desk: a top 1.2–1.6 × 0.6–0.8 m at 0.72–0.76 m, a drawer cabinet (three drawer
    fronts facing −y) under one end, and two legs or a side panel at the other."""
    length, width, height, top = (rng.uniform(1.2, 1.6), rng.uniform(0.6, 0.8),
                                  rng.uniform(0.72, 0.76), 0.03)
    parts = [box_part(length, width, top, (0, 0, height - top / 2))]
    side = float(rng.choice([-1.0, 1.0]))
    cab_w, below = rng.uniform(0.38, 0.45), height - top
    cab_x = side * (length / 2 - cab_w / 2 - 0.02)
    parts.append(box_part(cab_w, width - 0.06, below - 0.02, (cab_x, 0.0, 0.01 + below / 2)))
    drawer_h = (below - 0.08) / 3
    for k in range(3):
        parts.append(box_part(cab_w - 0.03, 0.015, drawer_h - 0.02,
                              (cab_x, -(width - 0.06) / 2 - 0.0075,
                               0.05 + drawer_h * (k + 0.5))))
    far = -side * (length / 2 - 0.05)
    if rng.random() < 0.5:
        parts += [box_part(0.04, 0.04, below, (far, sy * (width / 2 - 0.05), below / 2))
                  for sy in (-1, 1)]
    else:
        parts.append(box_part(0.03, width - 0.04, below, (far, 0.0, below / 2)))
    return parts


def _table(rng: np.random.Generator, kind: str) -> list[Part]:
    if kind == "table_round":
        return round_table(rng)
    if kind == "desk":
        return desk(rng)
    pedestal = kind == "table_pedestal"
    length, width = (rng.uniform(0.7, 1.0),) * 2 if pedestal else (
        rng.uniform(0.9, 1.6), rng.uniform(0.6, 0.9))
    top, legs = _table_parts(length, width, rng.uniform(0.70, 0.76), pedestal)
    return [top, *legs]


TABLE_ODDS = {"table_legs": 0.35, "table_pedestal": 0.15, "table_round": 0.25, "desk": 0.25}
TABLE_REACH = {"table_legs": 0.8, "table_pedestal": 0.5, "table_round": 0.6, "desk": 0.8}
CHAIR_REACH = {"chair": 0.35, "swivel_chair": 0.35, "armchair": 0.45}


# -- clutter ----------------------------------------------------------------------------------

def clutter(rng: np.random.Generator) -> tuple[str, list[Part], float]:
    """A distractor that is no furniture: its kind, parts and footprint radius."""
    kind = str(rng.choice(["waste_bin", "plant", "bag", "lamp", "box"]))
    if kind == "waste_bin":
        r, h = rng.uniform(0.12, 0.18), rng.uniform(0.3, 0.4)
        return kind, [cylinder_part(r, h, (0, 0, h / 2))], r
    if kind == "plant":
        r, h = rng.uniform(0.12, 0.18), rng.uniform(0.25, 0.35)
        crown = rng.uniform(0.2, 0.35)
        return kind, [cylinder_part(r, h, (0, 0, h / 2)),
                      sphere_part(crown, (0, 0, h + crown * 0.8))], crown
    if kind == "bag":
        s = (rng.uniform(0.28, 0.4), rng.uniform(0.12, 0.2), rng.uniform(0.35, 0.48))
        return kind, [box_part(*s, (0, 0, s[2] / 2))], float(np.hypot(s[0], s[1]) / 2)
    if kind == "lamp":
        h = rng.uniform(1.3, 1.7)
        return kind, [cylinder_part(0.15, 0.02, (0, 0, 0.01)),
                      cylinder_part(0.012, h, (0, 0, h / 2)),
                      cylinder_part(0.18, 0.25, (0, 0, h + 0.1))], 0.18
    s = rng.uniform(0.25, 0.5, 3)
    return kind, [box_part(*s, (0, 0, s[2] / 2))], float(np.hypot(s[0], s[1]) / 2)


# -- scenes -----------------------------------------------------------------------------------

def _pick(rng: np.random.Generator, odds: dict[str, float]) -> str:
    names = list(odds)
    return names[int(rng.choice(len(names), p=np.array(list(odds.values())) /
                                sum(odds.values())))]


def furnish(rng: np.random.Generator, wide: bool) -> list[SceneObject]:
    """The furniture of an office scene: 0–2 tables, 1–3 chairs, a stool on some, 0–3 boxes
    (``wide``: also 1–4 distractors, and dark or shiny surfaces) on free spots of a
    2.4 × 2 m area 1.2–3.2 m in front of the camera."""
    objs: list[SceneObject] = []
    spots: list[np.ndarray] = []

    def free_spot(radius: float) -> np.ndarray | None:
        for _ in range(50):
            p = np.array([rng.uniform(-1.2, 1.2), rng.uniform(1.2, 3.2)])
            if all(np.linalg.norm(p - q) > radius + 0.6 for q in spots):
                spots.append(p)
                return p
        return None

    def place(name: str, parts: list[Part], p: np.ndarray, model: str, category: str,
              yaw: float) -> None:
        obj = _obj(name, parts, translation(*p, 0) @ rot_z(yaw), _color(rng), model=model,
                   category=category)
        objs.append(random_finish(rng, obj, darkest=0.12) if wide else obj)

    for i in range(int(rng.choice([0, 1, 1, 2]))):
        kind = _pick(rng, TABLE_ODDS)
        p = free_spot(TABLE_REACH[kind])
        if p is not None:
            place(f"table{i}", _table(rng, kind), p, kind, "table", rng.uniform(-0.3, 0.3))
    for i in range(int(rng.integers(1, 4))):
        kind = _pick(rng, CHAIR_ODDS)
        p = free_spot(CHAIR_REACH[kind])
        if p is not None:
            place(f"chair{i}", CHAIRS[kind](rng), p, kind, "chair", rng.uniform(0, 2 * np.pi))
    if rng.random() < 0.3:
        p = free_spot(0.25)
        if p is not None:
            place("stool0", stool(rng), p, "stool", "stool", rng.uniform(0, 2 * np.pi))
    for i in range(int(rng.integers(0, 4))):
        p = free_spot(0.3)
        if p is not None:
            s = rng.uniform(0.25, 0.5, 3)
            place(f"box{i}", [box_part(*s, (0, 0, s[2] / 2))], p, "box", "box",
                  rng.uniform(0, np.pi))
    if wide:
        for i in range(int(rng.integers(1, 5))):
            kind, parts, radius = clutter(rng)
            p = free_spot(radius)
            if p is not None:
                place(f"clutter{i}", parts, p, kind, "clutter", rng.uniform(0, np.pi))
    return objs


def office(seed: int) -> Scene:
    """Floor, walls, tables, chairs, stools and boxes (some scenes no table), seen by a
    TurtleBot-height Kinect (≈0.45 m)."""
    rng = np.random.default_rng([seed, 4])
    objs = _room(floor_role="support") + furnish(rng, wide=False)
    cam_h = rng.uniform(0.40, 0.50)
    eye = np.array([rng.uniform(-0.3, 0.3), -0.6, cam_h])
    target = np.array([rng.uniform(-0.4, 0.4), 2.2, rng.uniform(0.2, 0.45)])
    return Scene(family="office", seed=seed, camera=Camera(pose=look_at(eye, target).tolist()),
                 objects=objs)


def office_wide(seed: int) -> Scene:
    """The office's furniture with clutter, dark and glossy surfaces, seen from 0.3–1.4 m,
    pitched −5–35° (aimed at it ± 8°) and rolled ±10°, with 0.8–1.3× the sensor noise:
    for evaluation only (no choice is made on it)."""
    rng = np.random.default_rng([seed, 9])
    objs = _room(floor_role="support") + furnish(rng, wide=True)
    cam_h, ahead = rng.uniform(0.3, 1.4), 2.8
    # aimed at the furniture's middle (0.4 m high, 2.8 m ahead) give or take 8°
    pitch = np.clip(np.arctan2(cam_h - 0.4, ahead) + np.radians(rng.uniform(-8, 8)),
                    np.radians(-5), np.radians(35))
    roll = np.radians(rng.uniform(-10, 10))
    eye = np.array([rng.uniform(-0.3, 0.3), -0.6, cam_h])
    target = np.array([rng.uniform(-0.4, 0.4), eye[1] + ahead,
                       cam_h - ahead * np.tan(pitch)])
    pose = look_at(eye, target)
    pose[:3, :3] = pose[:3, :3] @ rot_z(roll)[:3, :3]  # about the optical axis
    return Scene(family="office_wide", seed=seed, camera=Camera(pose=pose.tolist()),
                 objects=objs, noise_scale=float(rng.uniform(*WIDE_NOISE)))


def office_tour(seed: int, frames: int = 50) -> Scene:
    """A closed 6 × 5 m office (four walls) with tables, chairs and boxes along the walls,
    and a TurtleBot-height Kinect driving once round a circle in the middle, looking
    outwards: ``frames`` true camera poses in ``trajectory``."""
    rng = np.random.default_rng([seed, 5])
    width, depth = 6.0, 5.0
    objs = [_obj("floor", [box_part(width, depth, 0.02)], translation(0, 0, -0.01),
                 [0.55, 0.5, 0.45], "support", "floor", "floor")]
    for name, size, at in (("wall_n", (width, 0.1, 2.5), (0, depth / 2, 1.25)),
                           ("wall_s", (width, 0.1, 2.5), (0, -depth / 2, 1.25)),
                           ("wall_e", (0.1, depth, 2.5), (width / 2, 0, 1.25)),
                           ("wall_w", (0.1, depth, 2.5), (-width / 2, 0, 1.25))):
        objs.append(_obj(name, [box_part(*size)], translation(*at), [0.85, 0.85, 0.8],
                         "background", "wall", "wall"))
    for i in range(8):  # furniture along the walls
        ang = 2 * np.pi * (i + rng.uniform(-0.2, 0.2)) / 8
        r = np.array([np.cos(ang) * (width / 2 - 0.7), np.sin(ang) * (depth / 2 - 0.7)])
        yaw = ang + np.pi / 2
        kind = rng.choice(["table", "chair", "box"])
        if kind == "table":
            top, legs = _table_parts(rng.uniform(0.9, 1.3), rng.uniform(0.6, 0.8),
                                     rng.uniform(0.70, 0.76), False)
            parts, cat = [top, *legs], "table"
        elif kind == "chair":
            parts, cat = four_leg_chair(rng, tilt=False), "chair"
        else:
            s3 = rng.uniform(0.3, 0.5, 3)
            parts, cat = [box_part(*s3, (0, 0, s3[2] / 2))], "box"
        objs.append(_obj(f"{cat}{i}", parts, translation(*r, 0) @ rot_z(yaw), _color(rng),
                         model=cat, category=cat))
    radius, cam_h = rng.uniform(0.5, 0.8), 0.45
    phase = rng.uniform(0, 2 * np.pi)
    poses = []
    for j in range(frames):
        a = phase + 2 * np.pi * j / frames
        eye = np.array([radius * np.cos(a), radius * np.sin(a), cam_h])
        out = np.array([np.cos(a + 0.5), np.sin(a + 0.5), 0.0])  # outwards, a bit ahead
        poses.append(look_at(eye, eye + out + np.array([0, 0, -0.1])).tolist())
    return Scene(family="office_tour", seed=seed, camera=Camera(pose=poses[0]),
                 objects=objs, trajectory=poses)

