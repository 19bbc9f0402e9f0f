"""Scene families: seeded, in the documented ranges, reproducible from their description."""

import numpy as np
import pytest

from cells.sim.families import FAMILIES, make_scene
from cells.sim.kinect_model import KinectNoise
from cells.sim.render import SceneRenderer
from cells.sim.scene import Scene


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_same_seed_same_scene(family):
    assert make_scene(family, 11) == make_scene(family, 11)
    assert make_scene(family, 11) != make_scene(family, 12)


def test_unknown_family_names_the_families():
    with pytest.raises(ValueError, match="unknown scene family 'kitchen'; families: tabletop"):
        make_scene("kitchen", 0)


def _objects(scene: Scene):
    return [o for o in scene.objects if o.role == "object"]


def test_tabletop_has_2_to_10_objects_and_a_robot_head_camera():
    counts, heads = [], set()
    for seed in range(12):
        s = make_scene("tabletop", seed)
        counts.append(len(_objects(s)))
        heads.add(round(float(np.asarray(s.camera.pose)[2, 3]), 2))
        assert sum(o.role == "support" for o in s.objects) == 1
    assert min(counts) >= 2 and max(counts) <= 10 and len(set(counts)) > 3
    assert heads == {0.7, 1.3}


def test_tabletop_objects_touch_and_hide_each_other_sometimes():
    touching = hidden = 0
    for seed in range(12):
        frame, truth = SceneRenderer(make_scene("tabletop", seed)).render(
            KinectNoise(), np.random.default_rng(0))
        hidden += sum(0 < o.visible_fraction < 0.9 for o in truth.objects)
        labels = truth.labels
        for a in range(2, labels.max() + 1):
            ring = np.zeros_like(labels, bool)
            m = labels == a
            ring[1:] |= m[:-1]
            ring[:-1] |= m[1:]
            ring[:, 1:] |= m[:, :-1]
            ring[:, :-1] |= m[:, 1:]
            touching += int(np.any(labels[ring & ~m] >= 2))
    assert touching > 0 and hidden > 0


def test_bin_parts_rest_without_interpenetration():
    from cells.sim.meshes import object_mesh
    for seed in range(3):
        s = make_scene("bin", seed)
        parts = [o for o in _objects(s)]
        assert 5 <= len(parts) <= 20
        assert 2 <= len({p.model for p in parts}) <= 4
        floor_top = 0.01
        for p in parts:
            v = object_mesh(p).transformed(p.matrix).vertices
            assert v[:, 2].min() >= floor_top - 2e-3, "a part sinks into the bin floor"
            assert v[:, 2].min() < 0.25, "a part floats above the pile"
        cam = np.asarray(s.camera.pose)
        assert 1.0 <= cam[2, 3] <= 1.2 and cam[2, 2] < -0.99  # looking straight down


def test_office_scenes_with_and_without_tables():
    kinds = [{o.category for o in _objects(make_scene("office", s))} for s in range(12)]
    assert any("table" in k for k in kinds) and any("table" not in k for k in kinds)
    assert any("chair" in k for k in kinds)
    heights = [np.asarray(make_scene("office", s).camera.pose)[2, 3] for s in range(5)]
    assert all(0.4 <= h <= 0.5 for h in heights)


def test_occlusion_target_is_partly_hidden():
    fractions = []
    for seed in range(6):
        _, truth = SceneRenderer(make_scene("occlusion", seed)).render(
            KinectNoise(), np.random.default_rng(0))
        target = next(o for o in truth.objects if o.label == 2)
        fractions.append(target.visible_fraction)
    assert min(fractions) < 0.9 and max(fractions) > 0.0


def test_scene_file_round_trip_renders_the_same_frame(tmp_path):
    scene = make_scene("tabletop", 4)
    for name in ("s.json", "s.yaml"):
        again = Scene.load(scene.save(tmp_path / name))
        assert again == scene
    a, _ = SceneRenderer(scene).render(KinectNoise(), np.random.default_rng(9))
    b, _ = SceneRenderer(Scene.load(tmp_path / "s.json")).render(KinectNoise(),
                                                                 np.random.default_rng(9))
    np.testing.assert_array_equal(a.depth, b.depth)


def test_ground_truth_poses_and_visible_fraction():
    scene = make_scene("tabletop", 5)
    renderer = SceneRenderer(scene)
    _, truth = renderer.render(KinectNoise(), np.random.default_rng(0))
    world_to_cam = np.linalg.inv(scene.camera.matrix)
    by_name = {o.name: o for o in scene.objects}
    labels = scene.labels()
    for obj in truth.objects:
        name = next(n for n, lab in labels.items() if lab == obj.label)
        np.testing.assert_allclose(obj.pose, world_to_cam @ by_name[name].matrix, atol=1e-9)
        assert 0.0 <= obj.visible_fraction <= 1.0
        assert obj.mesh is not None and len(obj.mesh.triangles) > 0
        assert obj.pixels == int((renderer.ideal()["labels"] == obj.label).sum())


def test_office_tour_moves_the_camera_and_drifts_the_odometry():
    import numpy as np

    from cells.sim.families import make_scene
    from cells.sim.kinect_model import KinectNoise, OdometryNoise
    from cells.sources.sim import SimSource
    scene = make_scene("office_tour", 0)
    assert len(scene.trajectory) == 50
    src = SimSource("office_tour", 0, 1, 50, KinectNoise())
    src.open()
    a, b = src.read(0), src.read(30)
    assert np.allclose(a.truth.camera_pose, scene.trajectory[0])
    assert np.allclose(b.truth.camera_pose, scene.trajectory[30])
    assert np.allclose(a.frame.pose, a.truth.camera_pose)  # odometry starts exact
    drift = b.frame.pose - b.truth.camera_pose
    assert np.abs(drift[:2, 3]).max() > 1e-3 and abs(drift[2, 3]) < 1e-9  # x, y only
    assert not np.array_equal(a.frame.depth, b.frame.depth)
    again = SimSource("office_tour", 0, 1, 50, KinectNoise())
    again.open()
    assert np.array_equal(again.read(30).frame.pose, b.frame.pose)  # reproducible
    exact = SimSource("office_tour", 0, 1, 50, KinectNoise(),
                      odometry=OdometryNoise(translation=0, rotation=0, yaw_per_metre=0))
    exact.open()
    assert np.allclose(exact.read(30).frame.pose, b.truth.camera_pose, atol=1e-6)


def test_a_bin_of_a_databases_models_holds_only_those_models(tmp_path):
    """CAD meshes (the machined set, millimetres) rendered as bin parts; a model from a
    point cloud alone gets a reconstructed surface."""
    from cells.models.model import Model, load_model_file
    from cells.sim.families import bin_scene
    from cells.sim.model_parts import model_parts
    from tests.conftest import REPO
    folder = REPO / "tests" / "data" / "parts" / "machined"
    nut = load_model_file("hex_nut", folder / "hex_nut.stl", "mm")
    blob = Model("blob", nut.points, nut.normals)  # no mesh: reconstructed
    parts = model_parts([nut, blob])
    assert parts["hex_nut"][0].kind == "mesh" and len(parts["blob"][0].triangles) > 100
    scene = bin_scene(5000, parts)
    models = {o.model for o in scene.objects if o.category == "part"}
    assert models and models <= {"hex_nut", "blob"}
    again = bin_scene(5000, parts)
    assert [o.pose for o in again.objects] == [o.pose for o in scene.objects]


def test_a_mesh_part_naming_missing_vertices_is_refused():
    import pydantic

    from cells.sim.scene import Part
    with pytest.raises(pydantic.ValidationError, match="triangles name vertices"):
        Part(kind="mesh", vertices=[[0, 0, 0], [1, 0, 0]], triangles=[[0, 1, 2]])


def test_bin_wide_keeps_the_pile_and_varies_the_view_and_the_finish():
    from cells.sim.families import bin_scene
    tilts, finishes = [], set()
    for seed in range(6):
        narrow, wide = bin_scene(seed), make_scene("bin_wide", seed)
        assert [o.pose for o in wide.objects] == [o.pose for o in narrow.objects]
        cam = wide.camera.matrix
        assert 0.8 <= cam[2, 3] <= 1.5
        tilts.append(np.degrees(np.arccos(-cam[2, 2])))
        view = SceneRenderer(wide).ideal()
        bin_floor = wide.labels()["bin_floor"]
        assert (view["labels"] == bin_floor).sum() > 5000  # the bin stays in view
        finishes |= {("dark" if o.reflectance < 1 else "glossy" if o.shiny else "matte")
                     for o in _objects(wide)}
    assert max(tilts) > 10 and all(t <= 25.5 for t in tilts)
    assert {"matte", "glossy"} <= finishes


def test_only_the_bin_families_take_parts():
    from cells.sim.families import _part_models
    parts = {"tee": _part_models()["tee"]}
    assert {o.model for o in _objects(make_scene("bin_wide", 3, parts))} == {"tee"}
    with pytest.raises(ValueError, match="only the bin families take parts"):
        make_scene("office", 3, parts)
