"""``tabletop_wide``: table tops as the world has them, for evaluation only.

The ``tabletop`` family's choices were made on a robot head at 1.30 or 0.70 m; this one
randomizes what it held fixed, and adds the clutter it lacked (Tobin et al., "Domain
Randomization for Transferring Deep Neural Networks from Simulation to the Real World",
IROS 2017: vary what the model should not depend on):

- the camera 0.3–1.0 m above a table 0.4–0.9 m high, 0.5–1.2 m away from any side,
  aimed at the objects give or take 0.1 m, rolled ±10°;
- dark surfaces that return little infrared and glossy ones that glare where they
  mirror the projector (``SceneObject.reflectance``, ``shiny``), 0.8–1.3× the error
  model's noise;
- clutter kinds, each object's ``category``: ``standing`` (the table-top family's
  objects), ``stacked`` (a box on a box), ``lying`` (books, flat boxes on their large face,
  cans on their side: 2–5 cm tall), ``nested`` (a bottle or a fruit standing in a bowl:
  two objects), ``row`` (3–5 objects side by side, each touching the next).

Metres, radians, z up; the table top is the support (label 1).
"""

from __future__ import annotations

import numpy as np

from cells.sim.build import _color, _obj, _table_room, _tabletop_object, fits_on_table
from cells.sim.finishes import random_finish
from cells.sim.scene import (
    Camera,
    Part,
    Scene,
    box_part,
    cylinder_part,
    look_at,
    mesh_part,
    rot_z,
    sphere_part,
    translation,
)

CLUTTER_KINDS = ("standing", "stacked", "lying", "nested", "row")
CLUTTER_ODDS = (0.35, 0.1, 0.2, 0.15, 0.2)
WIDE_NOISE = (0.8, 1.3)
Group = list[tuple[list[Part], np.ndarray, str, str]]  # parts, local pose, model, kind


def bowl(outer_bottom: float, outer_top: float, height: float, wall: float,
         segments: int = 32) -> Part:
    """An open bowl (a truncated cone shell, bottom at z = 0) as a mesh part: radii at its
    foot and rim, height and wall thickness, metres."""
    profile = [(0.0, wall), (outer_bottom - wall, wall), (outer_top - wall, height),
               (outer_top, height), (outer_bottom, 0.0), (0.0, 0.0)]
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    verts = np.array([[r * np.cos(a), r * np.sin(a), z] for r, z in profile for a in ang])
    tris = []
    for i in range(len(profile) - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            tris += [[a, b, d], [a, d, c]]
    return mesh_part(verts, np.array(tris))


def _lying_object(rng: np.random.Generator) -> tuple[list[Part], float, str]:
    """A book, a flat box on its large face or a can on its side: parts, footprint
    radius, model."""
    kind = str(rng.choice(["book", "flat_box", "can"]))
    if kind == "can":
        r, length = rng.uniform(0.025, 0.04), rng.uniform(0.09, 0.15)
        offset = np.array([[0.0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, r], [0, 0, 0, 1]])
        return ([Part(kind="cylinder", size=[r, length], offset=offset.tolist())],
                float(np.hypot(length / 2, r)), kind)
    sx, sy = rng.uniform(0.14, 0.26), rng.uniform(0.1, 0.19)
    sz = rng.uniform(0.02, 0.035) if kind == "book" else rng.uniform(0.03, 0.05)
    return [box_part(sx, sy, sz, (0, 0, sz / 2))], float(np.hypot(sx, sy) / 2), kind


def _group(rng: np.random.Generator, kind: str) -> tuple[Group, float]:
    """One clutter unit of ``kind``: its objects (parts, pose in the unit's frame, model,
    kind) and the unit's footprint radius."""
    if kind == "standing":
        parts, r, model, _ = _tabletop_object(rng)
        return [(parts, np.eye(4), model, kind)], r
    if kind == "stacked":
        a = rng.uniform(0.08, 0.16, 3) * (1, 1, 0.5)
        top = a * rng.uniform(0.5, 0.85, 3)
        return ([([box_part(*a, (0, 0, a[2] / 2))], np.eye(4), "box", kind),
                 ([box_part(*top, (0, 0, top[2] / 2))],
                  translation(0, 0, a[2]) @ rot_z(rng.uniform(-0.5, 0.5)), "box", kind)],
                float(np.hypot(a[0], a[1]) / 2))
    if kind == "lying":
        parts, r, model = _lying_object(rng)
        return [(parts, np.eye(4), model, kind)], r
    if kind == "nested":
        rb, rt = rng.uniform(0.04, 0.055), rng.uniform(0.075, 0.1)
        h, wall = rng.uniform(0.05, 0.075), 0.006
        inner: Group = [([bowl(rb, rt, h, wall)], np.eye(4), "bowl", kind)]
        if rng.random() < 0.5:  # a bottle standing in it
            r = rng.uniform(0.022, min(0.035, rb - wall - 0.004))
            bh = rng.uniform(0.1, 0.18)
            thing = [cylinder_part(r, bh, (0, 0, bh / 2)), sphere_part(r, (0, 0, bh))]
            return inner + [(thing, translation(0, 0, wall), "bottle", kind)], rt
        r = rng.uniform(0.03, 0.045)  # a fruit resting in it
        lift = wall + max(r - np.sqrt(max(r * r - (rb - wall) ** 2, 0)), 0.0)
        return inner + [([sphere_part(r, (0, 0, r))], translation(0, 0, lift), "fruit",
                         kind)], rt
    # a row: boxes and cans side by side along x, each touching the next
    out: Group = []
    x = 0.0
    for _ in range(int(rng.integers(3, 6))):
        if rng.random() < 0.5:
            sx, sy, sz = rng.uniform(0.04, 0.09), rng.uniform(0.05, 0.1), rng.uniform(0.06, 0.2)
            out.append(([box_part(sx, sy, sz, (0, 0, sz / 2))], translation(x + sx / 2, 0, 0),
                        "box", kind))
            x += sx
        else:
            r, h = rng.uniform(0.025, 0.045), rng.uniform(0.08, 0.2)
            out.append(([cylinder_part(r, h, (0, 0, h / 2))], translation(x + r, 0, 0),
                        "cylinder", kind))
            x += 2 * r
    centre = translation(-x / 2, 0, 0)
    return [(p, centre @ pose, m, k) for p, pose, m, k in out], x / 2 + 0.05


def tabletop_wide(seed: int) -> Scene:
    """A table with 2–8 clutter units on it (see the module doc): for evaluation only."""
    rng = np.random.default_rng([seed, 11])
    height = rng.uniform(0.4, 0.9)
    length, width = rng.uniform(0.9, 1.6), rng.uniform(0.6, 1.0)
    objs = _table_room(length, width, height)
    if rng.random() < 0.15:
        objs[-2].reflectance = float(rng.uniform(0.3, 0.6))  # a dark table top
    aim = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), height])
    heading = rng.uniform(-np.pi / 2 - 1.0, -np.pi / 2 + 1.0)
    reach, above = rng.uniform(0.5, 1.2), rng.uniform(0.3, 1.0)
    eye = aim + [reach * np.cos(heading), reach * np.sin(heading), above]
    pose = look_at(eye, aim)
    pose[:3, :3] = pose[:3, :3] @ rot_z(np.radians(rng.uniform(-10, 10)))[:3, :3]
    camera = Camera(pose=pose.tolist())
    half = np.array([length / 2, width / 2])
    placed: list[tuple[np.ndarray, float]] = []
    n_units = int(rng.integers(2, 9))
    count = 0
    for _ in range(n_units * 30):
        if len(placed) == n_units:
            break
        kind = str(rng.choice(CLUTTER_KINDS, p=CLUTTER_ODDS))
        group, radius = _group(rng, kind)
        if placed and rng.random() < 0.4:  # against an existing unit
            c, r = placed[int(rng.integers(len(placed)))]
            ang = rng.uniform(0, 2 * np.pi)
            xy = c + (r + radius) * np.array([np.cos(ang), np.sin(ang)])
        else:
            xy = aim[:2] + rng.uniform(-1, 1, 2) * np.minimum(half - 0.1, 0.35)
        if not fits_on_table(xy, radius, half, placed, camera, height):
            continue
        placed.append((xy, radius))
        unit = translation(xy[0], xy[1], height) @ rot_z(rng.uniform(0, np.pi))
        for parts, local, model, clutter in group:
            obj = _obj(f"object{count}", parts, unit @ local, _color(rng), model=model,
                       category=clutter)
            objs.append(random_finish(rng, obj))
            count += 1
    return Scene(family="tabletop_wide", seed=seed, camera=camera, objects=objs,
                 noise_scale=float(rng.uniform(*WIDE_NOISE)))
