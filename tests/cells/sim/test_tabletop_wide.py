"""tabletop_wide: every clutter kind, cameras and materials the tabletop family holds fixed."""

import numpy as np

from cells.sim.families import make_scene
from cells.sim.meshes import object_mesh
from cells.sim.render import render_scene
from cells.sim.tabletop_wide import CLUTTER_KINDS, bowl


def _objects(scene):
    return [o for o in scene.objects if o.role == "object"]


def _world_vertices(obj):
    return object_mesh(obj).transformed(obj.matrix).vertices


def test_every_clutter_kind_and_a_varied_view():
    scenes = [make_scene("tabletop_wide", s) for s in range(30)]
    kinds = {o.category for sc in scenes for o in _objects(sc)}
    assert kinds == set(CLUTTER_KINDS)
    table_top = [next(o for o in sc.objects if o.role == "support") for sc in scenes]
    above = [sc.camera.matrix[2, 3] - np.asarray(t.parts[0].offset)[2, 3]
             for sc, t in zip(scenes, table_top)]
    assert min(above) < 0.45 and max(above) > 0.85 and all(0.25 < a < 1.05 for a in above)
    rolls = [np.degrees(np.arcsin(sc.camera.matrix[2, 0])) for sc in scenes]
    assert min(rolls) < -5 and max(rolls) > 5
    objs = [o for sc in scenes for o in _objects(sc)]
    assert any(o.reflectance < 0.5 for o in objs) and any(o.shiny for o in objs)
    assert len({sc.noise_scale for sc in scenes}) > 1


def test_lying_objects_are_flat_and_nested_ones_stand_in_their_bowl():
    lying, nested = [], []
    for s in range(40):
        scene = make_scene("tabletop_wide", s)
        for o in _objects(scene):
            if o.category == "lying":
                v = _world_vertices(o)
                lying.append(np.ptp(v[:, 2]))
        bowls = [o for o in _objects(scene) if o.model == "bowl"]
        for b in bowls:
            inner = [o for o in _objects(scene) if o.category == "nested" and o.model != "bowl"
                     and np.linalg.norm(o.matrix[:2, 3] - b.matrix[:2, 3]) < 1e-6]
            assert len(inner) == 1, "a bowl holds one bottle or fruit"
            nested.append(inner[0].matrix[2, 3] - b.matrix[2, 3])
    assert lying and max(lying) <= 0.081 and np.median(lying) < 0.06
    assert nested and all(0 < lift < 0.08 for lift in nested)  # on the bowl's inner floor


def test_a_row_is_objects_each_touching_the_next():
    for s in range(60):
        row = [o for o in _objects(make_scene("tabletop_wide", s)) if o.category == "row"]
        if len(row) >= 3:
            break
    centres = np.array([o.matrix[:2, 3] for o in row[:3]])
    gaps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    half = [(_world_vertices(o)[:, :2].max(axis=0) - _world_vertices(o)[:, :2].min(axis=0))
            for o in row[:3]]
    assert len(row) >= 3 and np.all(gaps < 0.2)
    assert all(g <= np.linalg.norm(a) / 2 + np.linalg.norm(b) / 2
               for g, a, b in zip(gaps, half[:-1], half[1:]))


def test_a_bowl_is_an_open_shell_and_renders():
    part = bowl(0.05, 0.09, 0.06, 0.006)
    v = np.asarray(part.vertices)
    assert np.isclose(v[:, 2].max(), 0.06) and np.isclose(np.hypot(v[:, 0], v[:, 1]).max(),
                                                           0.09)
    scene = next(sc for sc in (make_scene("tabletop_wide", s) for s in range(40))
                 if any(o.model == "bowl" for o in _objects(sc)))
    _, truth = render_scene(scene, seed=0)
    bowls = [o for o in truth.objects if o.model == "bowl"]
    assert bowls and all(o.pixels > 0 for o in bowls)
