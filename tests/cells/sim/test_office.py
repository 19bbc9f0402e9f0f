"""Office scenes: every furniture kind stands on the floor at its documented heights; the
wide range varies the camera and the materials; dark surfaces drop out far away, glossy
ones at the highlight."""

import numpy as np
import pytest

from cells.sim import office
from cells.sim.families import make_scene
from cells.sim.kinect_model import infrared_dropout
from cells.sim.meshes import object_mesh
from cells.sim.scene import SceneObject

BUILDERS = {**office.CHAIRS, "stool": office.stool, "table_round": office.round_table,
            "desk": office.desk}


def _extent(parts):
    obj = SceneObject(name="x", parts=parts, pose=np.eye(4).tolist())
    return object_mesh(obj).vertices


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_each_kind_stands_on_the_floor(kind):
    for seed in range(5):
        v = _extent(BUILDERS[kind](np.random.default_rng(seed)))
        assert abs(v[:, 2].min()) < 2e-3, f"{kind} does not stand on the floor"
        top = v[:, 2].max()
        assert {"chair": 0.7 < top < 1.1, "swivel_chair": 0.85 < top < 1.35,
                "armchair": 0.7 < top < 1.0, "stool": 0.44 < top < 0.67,
                "table_round": 0.69 < top < 0.77, "desk": 0.71 < top < 0.77}[kind], top


def test_a_swivel_chair_has_one_column_on_a_five_star_base():
    parts = office.swivel_chair(np.random.default_rng(1))
    columns = [p for p in parts if p.kind == "cylinder"]
    casters = [p for p in parts if p.kind == "sphere"]
    assert len(columns) == 1 and len(casters) == 5
    arms_at = [np.asarray(p.offset)[:2, 3] for p in parts if p.kind == "box"
               and np.asarray(p.offset)[2, 3] < 0.12]
    angles = np.sort(np.degrees(np.arctan2(*np.array(arms_at).T[::-1])) % 360)
    assert len(arms_at) == 5 and np.allclose(np.diff(angles), 72, atol=1e-6)


def test_the_office_family_holds_every_kind_and_the_wide_range_varies_the_view():
    models = {o.model for s in range(60) for o in make_scene("office", s).objects}
    assert set(office.TABLE_KINDS + office.CHAIR_KINDS + ("stool",)) <= models
    wide = [make_scene("office_wide", s) for s in range(40)]
    heights = [sc.camera.matrix[2, 3] for sc in wide]
    rolls = [np.degrees(np.arcsin(sc.camera.matrix[2, 0])) for sc in wide]
    assert min(heights) < 0.5 and max(heights) > 1.1
    assert min(rolls) < -5 and max(rolls) > 5
    assert {sc.noise_scale for sc in wide} != {1.0}
    objs = [o for sc in wide for o in sc.objects]
    assert any(o.reflectance < 0.5 for o in objs) and any(o.shiny for o in objs)
    assert any(o.category == "clutter" for o in objs)
    narrow = [o for s in range(20) for o in make_scene("office", s).objects]
    assert all(o.reflectance == 1 and not o.shiny for o in narrow)


def test_dark_surfaces_drop_out_far_glossy_ones_at_the_highlight_matte_ones_never():
    rng = np.random.default_rng(0)
    depth = np.full((40, 40), 1.0, np.float32)
    depth[:, 20:] = 4.0
    theta = np.zeros_like(depth)
    matte = infrared_dropout(depth, theta, np.ones_like(depth), np.zeros(depth.shape, bool),
                             rng)
    assert not matte.any()
    dark = infrared_dropout(depth, theta, np.full_like(depth, 0.15),
                            np.zeros(depth.shape, bool), rng)
    assert not dark[:, :20].any() and dark[:, 20:].all()  # 1 m returns, 4 m does not
    middle = infrared_dropout(np.full_like(depth, 2.5), theta, np.full_like(depth, 0.15),
                              np.zeros(depth.shape, bool), rng)
    assert 0.3 < middle.mean() < 0.95  # in between: in patches, by chance
    glossy = np.ones(depth.shape, bool)
    assert infrared_dropout(depth, theta, np.ones_like(depth), glossy, rng).all()  # glare
    oblique = np.full_like(depth, np.radians(40))
    assert not infrared_dropout(depth, oblique, np.ones_like(depth), glossy, rng).any()
