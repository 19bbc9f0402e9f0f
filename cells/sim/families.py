"""Seeded procedural scene families: tabletop, bin, occlusion, occlusion_wide, and those
of :mod:`cells.sim.tabletop_wide`, :mod:`cells.sim.bin_wide` and :mod:`cells.sim.office`
(office, office_wide, office_tour).

Each generator takes a seed and returns a :class:`~cells.sim.scene.Scene`; the same seed
always gives the same scene. Camera placements follow the use cases: a robot head at 1.30 m
or 0.70 m looking at a table 0.8–1.3 m away; a TurtleBot-height Kinect (≈0.45 m) in an
office; a bin camera facing down from 1.0–1.2 m. ``occlusion_wide`` is for evaluation
only (no choice is made on it): targets of shapes the occlusion family has not
(composites, stepped blocks, L shapes, objects lying on their side, rounded ones), seen
from 0.6–1.6 m above the table at a pitch of 25–70°.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cells.sim.bin_wide import widen_bin
from cells.sim.build import (  # noqa: F401 (re-exported)
    _color,
    _in_view,
    _obj,
    _room,
    _table_parts,
    _table_room,
    _tabletop_object,
    fits_on_table,
)
from cells.sim.office import office, office_tour, office_wide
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
from cells.sim.tabletop_wide import tabletop_wide

# -- table-top objects ----------------------------------------------------------------------

def _occluder(rng: np.random.Generator, name: str, to_cam: np.ndarray,
              side_dir: np.ndarray, radius: float, height: float,
              gaps: tuple[float, float], spread: float, snap: bool) -> SceneObject:
    """A table-top object between the target (footprint ``radius``, at the origin) and
    the camera (unit ``to_cam`` on the table), touching it half the time, else ``gaps``
    away (m), shifted sideways by up to ``spread`` of both radii; with ``snap`` a touching
    one is moved along its direction to touch exactly."""
    occ_parts, r, occ_model, occ_cat = _tabletop_object(rng)
    touching = rng.random() < 0.5
    gap = 0.0 if touching else rng.uniform(*gaps)
    offset = rng.uniform(-spread, spread) * (radius + r)
    xy = to_cam * (radius + r + gap + 0.002) + side_dir * offset
    if touching and snap:
        xy = xy / np.linalg.norm(xy) * (radius + r)
    pose = translation(xy[0], xy[1], height) @ rot_z(rng.uniform(0, 3))
    return _obj(name, occ_parts, pose, _color(rng), model=occ_model, category=occ_cat)


def _place_on_table(rng: np.random.Generator, n: int, half: tuple[float, float],
                    height: float, camera: Camera, prefix: str = "object"
                    ) -> list[SceneObject]:
    """Objects standing on the table top, in view; some touching, some in front of others."""
    camera_xy = np.asarray(camera.pose)[:2, 3]
    placed: list[tuple[np.ndarray, float]] = []
    objs: list[SceneObject] = []
    for _ in range(n * 40):
        if len(objs) == n:
            break
        parts, radius, model, category = _tabletop_object(rng)
        mode = rng.random()
        if placed and mode < 0.3:  # touching an existing object
            (c, r) = placed[rng.integers(len(placed))]
            ang = rng.uniform(0, 2 * np.pi)
            xy = c + (r + radius) * np.array([np.cos(ang), np.sin(ang)])
        elif placed and mode < 0.5:  # in front of an existing object, as seen
            (c, r) = placed[rng.integers(len(placed))]
            to_cam = camera_xy - c
            to_cam /= np.linalg.norm(to_cam)
            side = np.array([-to_cam[1], to_cam[0]]) * rng.uniform(-r, r)
            xy = c + to_cam * (r + radius + rng.uniform(0.02, 0.08)) + side
        else:
            xy = rng.uniform(-1, 1, 2) * (np.asarray(half) - 0.1)
        if not fits_on_table(xy, radius, half, placed, camera, height):
            continue
        placed.append((xy, radius))
        pose = translation(xy[0], xy[1], height) @ rot_z(rng.uniform(0, np.pi))
        objs.append(_obj(f"{prefix}{len(objs)}", parts, pose, _color(rng),
                         model=model, category=category))
        if category == "stacked" and len(objs) < n:  # a second, smaller box on top
            base = parts[0].size
            top = [b * f for b, f in zip(base, rng.uniform(0.55, 0.85, 3))]
            top_pose = pose @ translation(0, 0, base[2]) @ rot_z(rng.uniform(-0.4, 0.4))
            objs.append(_obj(f"{prefix}{len(objs)}", [box_part(*top, (0, 0, top[2] / 2))],
                             top_pose, _color(rng), model="box", category="stacked"))
    return objs


def _robot_head_camera(rng: np.random.Generator, target: np.ndarray,
                       head_height: float) -> Camera:
    distance = rng.uniform(0.8, 1.3)
    ang = rng.uniform(-0.35, 0.35) - np.pi / 2  # roughly from -y, looking +y
    eye = np.array([target[0] + distance * np.cos(ang), target[1] + distance * np.sin(ang),
                    head_height])
    return Camera(pose=look_at(eye, target).tolist())


def tabletop(seed: int) -> Scene:
    """A table with 2–10 objects on it, seen by a robot head at 1.30 m or 0.70 m."""
    rng = np.random.default_rng([seed, 1])
    head = float(rng.choice([1.30, 0.70]))
    height = rng.uniform(0.70, 0.78) if head > 1.0 else rng.uniform(0.40, 0.50)
    length, width = rng.uniform(0.9, 1.6), rng.uniform(0.6, 1.0)
    objs = _table_room(length, width, height)
    camera = _robot_head_camera(rng, np.array([0.0, 0.0, height]), head)
    n = int(rng.integers(2, 11))
    objs += _place_on_table(rng, n, (length / 2, width / 2), height, camera)
    return Scene(family="tabletop", seed=seed, camera=camera, objects=objs)


def occlusion(seed: int) -> Scene:
    """A target object partly hidden by 1–3 others in front of it, some touching it."""
    rng = np.random.default_rng([seed, 2])
    height = rng.uniform(0.70, 0.78)
    objs = _table_room(1.2, 0.8, height)
    camera = _robot_head_camera(rng, np.array([0.0, 0.0, height + 0.05]), 1.30)
    cam_xy = np.asarray(camera.pose)[:2, 3]
    parts, radius, model, category = _tabletop_object(rng)
    objs.append(_obj("target", parts, translation(0, 0, height) @ rot_z(rng.uniform(0, 3)),
                     _color(rng), model=model, category=category))
    to_cam = cam_xy / np.linalg.norm(cam_xy)
    side_dir = np.array([-to_cam[1], to_cam[0]])
    objs += [_occluder(rng, f"occluder{i}", to_cam, side_dir, radius, height, (0.02, 0.1),
                       0.6, snap=True) for i in range(int(rng.integers(1, 4)))]
    return Scene(family="occlusion", seed=seed, camera=camera, objects=objs)


def _lying(part: Part, radius: float) -> Part:
    """A cylinder part laid on its side (axis along x), resting on z = 0."""
    offset = np.array([[0.0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, radius], [0, 0, 0, 1]])
    return Part(kind=part.kind, size=part.size, offset=offset.tolist())


WIDE_KINDS = ("composite", "stepped", "l_shape", "lying_cylinder", "lying_box", "sphere",
              "bottle", "box", "cylinder")


def _wide_object(rng: np.random.Generator) -> tuple[list[Part], float, str]:
    """Parts (bottom at z = 0), footprint radius and kind of an ``occlusion_wide``
    target: one object however many parts."""
    kind = str(rng.choice(WIDE_KINDS))
    if kind == "composite":  # a box with a cylinder standing on it
        sx, sy, sz = rng.uniform(0.08, 0.16), rng.uniform(0.08, 0.14), rng.uniform(0.04, 0.1)
        r, h = rng.uniform(0.02, min(sx, sy) / 2 - 0.005), rng.uniform(0.04, 0.12)
        return ([box_part(sx, sy, sz, (0, 0, sz / 2)), cylinder_part(r, h, (0, 0, sz + h / 2))],
                np.hypot(sx, sy) / 2, kind)
    if kind == "stepped":  # a block with a narrower block flush at one end on it
        sx, sy, sz = rng.uniform(0.1, 0.18), rng.uniform(0.06, 0.12), rng.uniform(0.03, 0.08)
        tx, tz = sx * rng.uniform(0.4, 0.6), rng.uniform(0.03, 0.08)
        return ([box_part(sx, sy, sz, (0, 0, sz / 2)),
                 box_part(tx, sy, tz, (-(sx - tx) / 2, 0, sz + tz / 2))],
                np.hypot(sx, sy) / 2, kind)
    if kind == "l_shape":  # two blocks in an L on the table
        a, b, w, h = (rng.uniform(0.1, 0.16), rng.uniform(0.08, 0.12),
                      rng.uniform(0.03, 0.05), rng.uniform(0.04, 0.12))
        return ([box_part(a, w, h, (0, -(b - w) / 2, h / 2)),
                 box_part(w, b - w, h, (-(a - w) / 2, w / 2, h / 2))],
                np.hypot(a, b) / 2, kind)
    if kind == "lying_cylinder":
        r, length = rng.uniform(0.025, 0.05), rng.uniform(0.08, 0.2)
        return [_lying(cylinder_part(r, length), r)], np.hypot(length / 2, r), kind
    if kind == "lying_box":  # a book or a flat box on its large face
        sx, sy, sz = rng.uniform(0.12, 0.22), rng.uniform(0.08, 0.16), rng.uniform(0.02, 0.04)
        return [box_part(sx, sy, sz, (0, 0, sz / 2))], np.hypot(sx, sy) / 2, kind
    if kind == "sphere":
        r = rng.uniform(0.03, 0.07)
        return [sphere_part(r, (0, 0, r))], r, kind
    if kind == "bottle":
        r, h = rng.uniform(0.03, 0.045), rng.uniform(0.10, 0.18)
        return [cylinder_part(r, h, (0, 0, h / 2)), sphere_part(r, (0, 0, h))], r, kind
    if kind == "box":
        sx, sy, sz = rng.uniform(0.05, 0.16), rng.uniform(0.05, 0.14), rng.uniform(0.04, 0.2)
        return [box_part(sx, sy, sz, (0, 0, sz / 2))], np.hypot(sx, sy) / 2, kind
    r, h = rng.uniform(0.03, 0.06), rng.uniform(0.06, 0.22)
    return [cylinder_part(r, h, (0, 0, h / 2))], r, kind


def occlusion_wide(seed: int) -> Scene:
    """A target of a shape the occlusion family has not (``WIDE_KINDS``) partly hidden by
    1–3 objects in front of it, some touching it, seen from 0.6–1.6 m above the table at
    a pitch of 25–70° from any side, with 0.8–1.3 times the error model's noise: for
    evaluation only."""
    rng = np.random.default_rng([seed, 7])
    height = rng.uniform(0.65, 0.8)
    objs = _table_room(1.6, 1.2, height)
    above, pitch = rng.uniform(0.6, 1.6), np.radians(rng.uniform(25, 70))
    heading = rng.uniform(0, 2 * np.pi)
    target_at = np.array([0.0, 0.0, height + 0.04])
    reach = above / np.tan(pitch)
    eye = target_at + [reach * np.cos(heading), reach * np.sin(heading), above - 0.04]
    camera = Camera(pose=look_at(eye, target_at).tolist())
    parts, radius, kind = _wide_object(rng)
    objs.append(_obj("target", parts, translation(0, 0, height) @ rot_z(rng.uniform(0, 3)),
                     _color(rng), model=kind, category=kind))
    noise_scale = float(rng.uniform(*WIDE_NOISE))
    to_cam = eye[:2] / np.linalg.norm(eye[:2])
    side_dir = np.array([-to_cam[1], to_cam[0]])
    # occluders drawn until the target is 15–60 % hidden (rendered without noise), or
    # the last draw after WIDE_DRAWS
    for _ in range(WIDE_DRAWS):
        occluders = [_occluder(rng, f"occluder{i}", to_cam, side_dir, radius, height,
                               (0.01, 0.06), 0.8, snap=False)
                     for i in range(int(rng.integers(1, 4)))]
        scene = Scene(family="occlusion_wide", seed=seed, camera=camera,
                      objects=objs + occluders, noise_scale=noise_scale)
        if WIDE_HIDDEN[0] <= 1 - _target_visible(scene) <= WIDE_HIDDEN[1]:
            break
    return scene


WIDE_DRAWS = 12  # occluder draws per occlusion_wide scene at most
WIDE_NOISE = (0.8, 1.3)  # the sensor noise, times the error model's
WIDE_HIDDEN = (0.15, 0.6)  # the share of the target to hide


def _target_visible(scene: Scene) -> float:
    """The visible share of the scene's ``target`` (noise-free render)."""
    from cells.sim.render import SceneRenderer
    label = scene.labels()["target"]
    return next(o.visible_fraction for o in SceneRenderer(scene).objects()
                if o.label == label)


# -- bin picking -------------------------------------------------------------------------------

def _part_models() -> dict[str, list[Part]]:
    """Non-symmetric part models (object frame centred near the part's middle)."""
    return {
        "bracket_l": [box_part(0.08, 0.03, 0.008, (0.0, 0, 0)),
                      box_part(0.008, 0.03, 0.05, (-0.036, 0, 0.029))],
        "tee": [box_part(0.07, 0.02, 0.02, (0, 0, 0)), box_part(0.02, 0.02, 0.05,
                                                                  (0.015, 0, -0.035))],
        "peg_block": [box_part(0.05, 0.035, 0.025, (0, 0, 0)),
                      cylinder_part(0.008, 0.04, (0.012, 0.006, 0.032))],
        "step": [box_part(0.06, 0.04, 0.015, (0, 0, 0)),
                 box_part(0.025, 0.04, 0.02, (0.0175, 0, 0.0175))],
    }


def _drop(part_mesh_vertices: np.ndarray, scene: object, others: list[np.ndarray],
          part_scene: object) -> float:
    """How far a part (vertices, world) can fall straight down before touching."""
    from cells.o3d import open3d as o3d
    down = np.zeros((len(part_mesh_vertices), 6), np.float32)
    down[:, :3] = part_mesh_vertices
    down[:, 5] = -1.0
    t = scene.cast_rays(o3d.core.Tensor(down))["t_hit"].numpy()
    best = float(np.min(t)) if len(t) else np.inf
    if others:
        pts = np.concatenate(others)
        up = np.zeros((len(pts), 6), np.float32)
        up[:, :3] = pts
        up[:, 5] = 1.0
        t_up = part_scene.cast_rays(o3d.core.Tensor(up))["t_hit"].numpy()
        best = min(best, float(np.min(t_up)))
    return best


def bin_scene(seed: int, parts: dict[str, list[Part]] | None = None) -> Scene:
    """A bin holding 5–20 parts of 2–4 part models (of ``parts``, model name → its
    pieces; default the simulator's own), randomly posed, resting on each other."""
    from scipy.spatial.transform import Rotation

    from cells.o3d import open3d as o3d
    from cells.sim.meshes import add_to_raycasting, object_mesh
    rng = np.random.default_rng([seed, 3])
    inner = np.array([0.40, 0.30])
    wall, wall_h = 0.01, 0.12
    objs = _room(walls=False)
    objs.append(_obj("bin_floor", [box_part(inner[0], inner[1], 0.01, (0, 0, 0.005))],
                     np.eye(4), [0.3, 0.35, 0.4], "support", "bin_floor", "bin"))
    walls = [box_part(inner[0] + 2 * wall, wall, wall_h, (0, s * (inner[1] + wall) / 2,
                                                          wall_h / 2)) for s in (-1, 1)]
    walls += [box_part(wall, inner[1], wall_h, (s * (inner[0] + wall) / 2, 0, wall_h / 2))
              for s in (-1, 1)]
    objs.append(_obj("bin_walls", walls, np.eye(4), [0.3, 0.35, 0.4], "background",
                     "bin_walls", "bin"))
    models = _part_models() if parts is None else parts
    kinds = int(rng.integers(2, 5))
    names = list(rng.choice(sorted(models), size=min(kinds, len(models)), replace=False))
    colors = {n: _color(rng) for n in names}
    rc = o3d.t.geometry.RaycastingScene()
    for o in objs:
        m = object_mesh(o).transformed(o.matrix)
        add_to_raycasting(rc, m)
    samples: list[np.ndarray] = []
    n_parts = int(rng.integers(5, 21))
    for i in range(n_parts):
        name = names[i % len(names)]
        probe = _obj("probe", models[name], np.eye(4), colors[name])
        mesh = object_mesh(probe)
        rot = np.eye(4)
        rot[:3, :3] = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
        local = mesh.transformed(rot).vertices
        dense = _surface_samples(mesh, rot, 300, rng)
        extent = np.ptp(local[:, :2], axis=0) / 2
        margin = np.maximum(inner / 2 - extent - 0.005, 0.0)
        xy = rng.uniform(-1, 1, 2) * margin
        start = translation(xy[0], xy[1], 0.5) @ rot
        pts = dense + np.array([xy[0], xy[1], 0.5])
        alone = o3d.t.geometry.RaycastingScene()
        wm = mesh.transformed(start)
        add_to_raycasting(alone, wm)
        fall = _drop(pts, rc, samples, alone)
        if not np.isfinite(fall):
            continue
        pose = translation(0, 0, -fall + 1e-4) @ start
        final = mesh.transformed(pose)
        add_to_raycasting(rc, final)
        samples.append(pts - np.array([0, 0, fall - 1e-4]))
        objs.append(_obj(f"part{i}", models[name], pose, colors[name], model=name,
                         category="part"))
    cam_h = rng.uniform(1.0, 1.2)
    eye = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), cam_h])
    camera = Camera(pose=look_at(eye, np.array([0.0, 0.0, 0.0]), up=(0.0, 1.0, 0.0)).tolist())
    return Scene(family="bin", seed=seed, camera=camera, objects=objs)


def _surface_samples(mesh: object, rot: np.ndarray, n: int,
                     rng: np.random.Generator) -> np.ndarray:
    """Vertices plus ``n`` uniform surface samples of a mesh, rotated by ``rot``."""
    v, tri = mesh.vertices, mesh.triangles
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    pick = rng.choice(len(tri), size=n, p=area / area.sum())
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[pick] + (s * (1 - r2))[:, None] * b[pick] + \
        (s * r2)[:, None] * c[pick]
    allp = np.concatenate([v, pts])
    return allp @ rot[:3, :3].T + rot[:3, 3]


FAMILIES: dict[str, Callable[[int], Scene]] = {
    "tabletop": tabletop, "tabletop_wide": tabletop_wide, "bin": bin_scene,
    "bin_wide": lambda seed: widen_bin(bin_scene(seed), seed),
    "occlusion": occlusion, "occlusion_wide": occlusion_wide, "office": office,
    "office_wide": office_wide, "office_tour": office_tour}


def make_scene(family: str, seed: int, parts: dict[str, list[Part]] | None = None
               ) -> Scene:
    """The scene of ``family`` for ``seed`` (a bin of ``parts`` when given);
    ``ValueError`` naming the families if unknown."""
    try:
        gen = FAMILIES[family]
    except KeyError:
        raise ValueError(f"unknown scene family '{family}'; families: "
                         f"{', '.join(FAMILIES)}") from None
    if parts is None:
        return gen(seed)
    if family not in ("bin", "bin_wide"):
        raise ValueError(f"only the bin families take parts; family '{family}' does not")
    scene = bin_scene(seed, parts)
    return scene if family == "bin" else widen_bin(scene, seed)
