"""Office furniture: structure removal, parts, patterns and recognition."""

import numpy as np
import pytest

from cells.filters.smoothing import DepthSmoothing
from cells.office.cells import (
    ExtractParts,
    RangeImagePlanes,
    RecognizeFurniture,
    RemoveStructure,
)
from cells.office.parts import FurniturePart
from cells.office.patterns import load_patterns, match_all
from cells.sim import families
from cells.sim import office
from cells.sim.office import four_leg_chair
from cells.sim.render import render_scene
from cells.sim.scene import Camera, Scene, box_part, look_at, rot_z, translation
from cells.types import PointCloud


def _office() -> Scene:
    """Floor, a table on four legs, a chair turned towards the camera and a box."""
    rng = np.random.default_rng(3)
    top, legs = families._table_parts(1.2, 0.7, 0.73, pedestal=False)
    objs = [families._obj("floor", [box_part(8, 8, 0.02)], translation(0, 0, -0.01),
                          [0.5, 0.5, 0.5], "support", "floor", "floor"),
            families._obj("table", [top, *legs], translation(-0.4, 2.0, 0), [0.6, 0.4, 0.3],
                          model="table_legs", category="table"),
            families._obj("chair", four_leg_chair(rng, tilt=False), translation(0.8, 1.6, 0)
                          @ rot_z(np.pi), [0.2, 0.6, 0.8], model="chair", category="chair"),
            families._obj("box", [box_part(0.4, 0.4, 0.35, (0, 0, 0.175))],
                          translation(-1.2, 1.3, 0), [0.8, 0.7, 0.2], model="box",
                          category="box")]
    cam = Camera(pose=look_at((0, -0.5, 0.45), (0, 2.2, 0.35)).tolist())
    return Scene(camera=cam, objects=objs)


@pytest.fixture(scope="module")
def office_frame():
    frame, truth = render_scene(_office(), seed=1)
    return frame, truth


def _pipeline(frame):
    cloud = PointCloud(frame.to_cloud().points[::2, ::2])
    cloud = DepthSmoothing().process(cloud)["cloud"]
    planes = RangeImagePlanes().process(cloud)["planes"]
    structure = RemoveStructure().process(cloud, planes, frame)["structure"]
    parts = ExtractParts().process(cloud, planes, structure)["parts"]
    return cloud, planes, structure, parts


def test_floor_comes_from_gravity_and_is_removed(office_frame):
    frame, truth = office_frame
    cloud, _, structure, _ = _pipeline(frame)
    floor_truth = truth.labels[::2, ::2] == 1
    assert structure.known
    assert (structure.floor & floor_truth).sum() > 0.95 * floor_truth.sum()
    furniture = truth.labels[::2, ::2] >= 2
    assert (structure.rest & furniture).sum() > 0.9 * furniture.sum()
    assert not structure.walls.any()  # nothing here is a large vertical plane


def test_without_a_pose_the_floor_plane_gives_gravity(office_frame):
    frame, _ = office_frame
    cloud, planes, with_pose, _ = _pipeline(frame)
    without = RemoveStructure().process(cloud, planes, None)["structure"]
    assert not without.known
    up_true = with_pose.to_world[2, :3]
    assert without.to_world[2, :3] @ up_true > np.cos(np.deg2rad(2))
    assert abs(without.to_world[2, 3] - with_pose.to_world[2, 3]) < 0.03  # camera height
    assert (without.floor == with_pose.floor).mean() > 0.98


def test_walls_are_large_vertical_planes_not_a_share_of_points():
    scene = _office()
    scene.objects.append(families._obj("wall", [box_part(8, 0.1, 2.5)],
                                       translation(0, 3.0, 1.25), [0.9, 0.9, 0.9],
                                       "background", "wall", "wall"))
    frame, truth = render_scene(scene, seed=2)
    _, _, structure, _ = _pipeline(frame)
    wall_label = truth.labels[::2, ::2] == 0
    wall_pixels = wall_label & np.isfinite(frame.depth[::2, ::2])
    assert (structure.walls & wall_pixels).sum() > 0.9 * wall_pixels.sum()
    for label in (2, 3, 4):  # the chair's back is a vertical plane, but small: not a wall
        furniture = truth.labels[::2, ::2] == label  # (edge pixels may read wall depth)
        assert (structure.walls & furniture).sum() < 0.01 * furniture.sum()


def test_parts_of_a_table_are_a_top_strip_and_legs_reaching_the_floor(office_frame):
    frame, truth = office_frame
    _, _, _, parts = _pipeline(frame)
    table = truth.labels[::2, ::2].reshape(-1) == 2
    mine = [p for p in parts.parts if table[p.pixels].mean() > 0.8]
    tops = [p for p in mine if p.height < 0.1 and p.length > 0.8 and 0.65 < p.top < 0.8]
    legs = [p for p in mine if p.kind == "vertical_stick" and p.bottom < 0.1
            and p.top > 0.6]
    assert tops and len(legs) >= 3
    assert all(p.primitive in ("plane", "cylinder", "box") and 0 <= p.fit <= 1
               for p in parts.parts)
    assert parts.labels.shape == table.reshape(truth.labels[::2, ::2].shape).shape


def test_table_and_chair_recognized_and_the_box_is_not(office_frame):
    frame, truth = office_frame
    _, _, _, parts = _pipeline(frame)
    objects = RecognizeFurniture().process(parts)["objects"]
    by_class = {}
    for o in objects:
        by_class.setdefault(o.cls, []).append(o)
    assert len(by_class.get("table", [])) == 1 and len(by_class.get("chair", [])) == 1
    table, chair = by_class["table"][0], by_class["chair"][0]
    assert np.linalg.norm(table.center[:2] - [-0.4, 2.0]) < 0.4
    assert np.linalg.norm(chair.center[:2] - [0.8, 1.6]) < 0.35
    assert table.score >= 0.75 and "top" in table.parts.values()
    d = table.as_dict()
    assert d["class"] == "table" and d["box"]["frame"] == "world" and d["parts"]


def _part(pid, kind, bottom, top, length, xy, width=0.03):
    z = np.linspace(bottom, top, 20)
    pts = np.column_stack([np.full(20, xy[0]), np.full(20, xy[1]), z])
    return FurniturePart(pid, kind, np.arange(20), pts.mean(axis=0), length, width, bottom,
                         top, "box", 1.0, pts)


def test_partial_matches_get_the_seen_share_of_the_pattern():
    top = _part(0, "horizontal_strip", 0.70, 0.73, 1.2, (0, 0))
    top.points = np.column_stack([np.linspace(-0.6, 0.6, 20), np.zeros(20),
                                  np.full(20, 0.72)])
    legs = [_part(i, "vertical_stick", 0.0, 0.69, 0.04, (x, 0.05))
            for i, x in ((1, -0.55), (2, 0.55))]
    patterns = load_patterns()
    full = match_all([top, *legs], patterns, 0.06)
    assert [(m.name, m.score) for m in full] == [("table", 0.75)]
    alone = match_all([top], patterns, 0.06)
    assert [(m.name, m.score) for m in alone] == [("table", 0.5)]
    assert match_all(legs, patterns, 0.06) == []  # legs without a top are not a table


def test_a_leg_must_end_under_the_top():
    top = _part(0, "horizontal_strip", 0.70, 0.73, 1.2, (0, 0))
    top.points = np.column_stack([np.linspace(-0.6, 0.6, 20), np.zeros(20),
                                  np.full(20, 0.72)])
    post = _part(1, "vertical_stick", 0.0, 0.90, 0.04, (0.5, 0.3))  # a chair's rear post
    matches = match_all([top, post], load_patterns(), 0.06)
    assert matches[0].roles == {0: "top"}



def test_a_top_seen_in_part_is_a_table_only_over_a_leg():
    top = _part(0, "horizontal_strip", 0.71, 0.74, 0.4, (0, 0))  # 0.4 m of a round top
    top.points = np.column_stack([np.linspace(-0.2, 0.2, 20), np.zeros(20),
                                  np.full(20, 0.73)])
    pedestal = _part(1, "vertical_stick", 0.02, 0.70, 0.08, (0.0, 0.05))
    assert match_all([top], load_patterns(), 0.06) == []
    matches = match_all([top, pedestal], load_patterns(), 0.06)
    assert [(m.name, m.pattern, sorted(m.roles)) for m in matches] == [
        ("table", "table_part_seen", [0, 1])]

def test_own_patterns_from_yaml(tmp_path):
    path = tmp_path / "stool.yaml"
    path.write_text("patterns:\n  stool:\n    threshold: 0.5\n    parts:\n"
                    "      seat: {weight: 0.5, required: true, where: {top: [0.6, 0.8],"
                    " height: [0, 0.1]}}\n"
                    "      leg: {weight: 0.25, count: 2, where: {kind: [vertical_stick]}}\n"
                    "    touch:\n      - [seat, leg, 0.3]\n")
    seat = _part(0, "blob", 0.68, 0.72, 0.3, (0, 0))
    leg = _part(1, "vertical_stick", 0.0, 0.66, 0.03, (0.1, 0))
    cell = RecognizeFurniture(patterns=str(path))
    from cells.office.parts import PartSet
    out = cell.process(PartSet([seat, leg], np.zeros(2, np.int32), np.eye(4)))["objects"]
    assert [(o.cls, o.score) for o in out] == [("stool", 0.75)]


def test_bad_pattern_files_are_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("patterns:\n  t:\n    parts:\n      top: {weight: 1}\n"
                   "    touch:\n      - [top, leg]\n")
    with pytest.raises(ValueError, match=r"bad\.yaml.*unknown role 'leg'"):
        RecognizeFurniture(patterns=str(bad))
    with pytest.raises(ValueError, match="missing.yaml: cannot read"):
        RecognizeFurniture(patterns=str(tmp_path / "missing.yaml"))



def _panel(pid, bottom, top, x0, x1, y0, y1):
    """A vertical panel part from (x0, y0) to (x1, y1), ``bottom`` to ``top`` metres."""
    t, z = np.meshgrid(np.linspace(0, 1, 15), np.linspace(bottom, top, 15))
    pts = np.column_stack([x0 + (x1 - x0) * t.ravel(), y0 + (y1 - y0) * t.ravel(),
                           z.ravel()])
    return FurniturePart(pid, "vertical_plane", np.arange(len(pts)), pts.mean(axis=0),
                         float(np.hypot(x1 - x0, y1 - y0)), 0.01, bottom, top, "plane",
                         1.0, pts)


def test_an_armchair_seen_at_a_corner_is_one_chair_and_two_apart_are_two():
    def armchair_at(x, first):
        rear = _panel(first, 0.1, 0.82, x + 0.35, x + 0.35, 0.0, 0.7)  # its side
        front = _panel(first + 1, 0.1, 0.62, x - 0.35, x + 0.35, 0.0, 0.0)
        back = _panel(first + 2, 0.5, 0.85, x - 0.25, x + 0.25, 0.5, 0.5)
        back.kind = "blob"
        foot = _part(first + 3, "blob", 0.0, 0.1, 0.05, (x + 0.33, 0.05))
        return [rear, front, back, foot]

    cell = RecognizeFurniture()
    from cells.office.parts import PartSet
    one = cell.process(PartSet(armchair_at(0.0, 0), np.zeros(2, np.int32), np.eye(4)))
    chairs = [o for o in one["objects"] if o.cls == "chair"]
    assert len(chairs) == 1 and {"rear", "front"} <= set(chairs[0].parts.values())
    two = cell.process(PartSet(armchair_at(0.0, 0) + armchair_at(1.5, 10),
                               np.zeros(2, np.int32), np.eye(4)))
    assert [o.cls for o in two["objects"]] == ["chair", "chair"]



def test_of_equal_scores_the_match_explaining_more_parts_wins():
    side = _panel(0, 0.1, 0.59, 0.0, 0.0, 0.0, 0.6)  # an armchair's side, seen alone
    arms = []
    for pid, x in ((1, 0.0), (2, 0.55)):  # the two arms' tops, 0.6 m above the floor
        arm = _panel(pid, 0.6, 0.61, x, x, 0.0, 0.5)
        arm.kind, arm.width = "horizontal_plane", 0.12
        arms.append(arm)
    matches = match_all([side, *arms], load_patterns(), 0.06)
    # an arm's top alone would be a table's top (0.5); the armchair holds all three (0.5)
    assert [(m.pattern, m.score, sorted(m.roles)) for m in matches] == [
        ("armchair", 0.5, [0, 1, 2])]


def test_a_seat_on_legs_is_a_stool_unless_a_back_rises_beside_it():
    seat = _part(0, "horizontal_plane", 0.44, 0.48, 0.36, (0.0, 0.0), width=0.34)
    seat.points = np.column_stack([np.linspace(-0.18, 0.18, 20), np.zeros(20),
                                   np.full(20, 0.46)])
    legs = [_part(i, "vertical_stick", 0.0, 0.44, 0.04, (x, 0.0))
            for i, x in ((1, -0.16), (2, 0.16))]
    alone = match_all([seat, *legs], load_patterns(), 0.06)
    assert [m.name for m in alone] == ["stool"]
    post = _part(3, "vertical_stick", 0.02, 0.9, 0.04, (0.2, 0.0))  # a rear leg run on
    with_back = match_all([seat, *legs, post], load_patterns(), 0.06)
    assert [m.name for m in with_back] == ["chair"]


def test_a_box_before_a_desk_is_not_a_chair_though_its_top_is_a_seat_before_a_back():
    seat = _part(0, "horizontal_plane", 0.42, 0.46, 0.4, (0.0, 0.0), width=0.35)
    seat.points = np.column_stack([np.linspace(-0.2, 0.2, 20), np.zeros(20),
                                   np.full(20, 0.45)])
    back = _panel(1, 0.48, 0.9, -0.2, 0.2, 0.2, 0.2)
    legs = [_part(i, "vertical_stick", 0.0, 0.42, 0.04, (x, -0.15))
            for i, x in ((2, -0.18), (3, 0.18))]
    assert [m.name for m in match_all([seat, back, *legs], load_patterns(), 0.06)] == [
        "chair"]
    front = _panel(4, 0.02, 0.44, -0.2, 0.2, -0.02, -0.02)  # a box's face, floor to top
    assert "chair" not in [m.name for m in match_all([seat, back, front], load_patterns(),
                                                     0.06)]

def test_a_chair_seen_from_behind_is_its_back_on_two_rear_legs_one_seen_in_part():
    back = _panel(0, 0.42, 0.84, -0.2, 0.2, 0.0, 0.0)  # the seat hidden behind it
    legs = [_part(1, "vertical_stick", 0.04, 0.41, 0.04, (-0.18, 0.02)),
            _part(2, "vertical_stick", 0.04, 0.22, 0.04, (0.18, 0.02))]  # a box hides
    matches = match_all([back, *legs], load_patterns(), 0.06)
    assert [(m.name, sorted(m.roles)) for m in matches] == [("chair", [0, 1, 2])]
    assert match_all([back, legs[1]], load_patterns(), 0.06) == []  # one stub: no chair


def test_a_far_part_meets_a_pattern_within_the_sensors_noise_at_its_range():
    def chair(range_m):
        back = _panel(0, 0.47, 0.8, -0.2, 0.2, 0.2, 0.2)
        seat = _part(1, "horizontal_plane", 0.42, 0.46, 0.4, (0.0, 0.0), width=0.35)
        seat.points = np.column_stack([np.linspace(-0.2, 0.2, 20), np.full(20, 0.1),
                                       np.full(20, 0.45)])
        leg = _part(2, "vertical_stick", 0.04, 0.42, 0.04, (0.18, -0.15))
        leg.top = 0.185  # 1.5 cm short of a leg: noise at 3.5 m, not at 1.5 m
        for part in (back, seat, leg):
            part.range = range_m
        return [back, seat, leg]

    def roles(range_m, slack):
        return [sorted(m.roles.values()) for m in match_all(
            chair(range_m), load_patterns(), 0.06, noise_slack=slack)]

    assert roles(3.5, 1.0) == [["back", "leg", "seat"]]  # σ(3.5 m) = 1.95 cm
    assert roles(1.5, 1.0) == [["back", "seat"]]  # σ(1.5 m) = 3.5 mm
    assert roles(3.5, 0.0) == [["back", "seat"]]  # exact ranges


def test_a_drawer_cabinet_under_a_desk_top_is_no_armchair_though_the_top_is_a_table():
    front = _panel(0, 0.1, 0.66, -0.35, 0.35, 0.0, 0.0)  # a cabinet's face on a plinth
    back = _panel(1, 0.5, 0.8, -0.3, 0.3, 0.5, 0.5)
    back.kind = "blob"
    arms = [_panel(2, 0.1, 0.66, -0.35, -0.35, 0.0, 0.5),
            _panel(3, 0.1, 0.66, 0.35, 0.35, 0.0, 0.5)]
    armchair = [front, back, *arms]
    assert [m.name for m in match_all(armchair, load_patterns(), 0.06)] == ["chair"]
    top = _part(4, "horizontal_plane", 0.71, 0.75, 1.2, (0.0, 0.3), width=0.7)
    x, y = np.meshgrid(np.linspace(-0.6, 0.6, 13), np.linspace(0.0, 0.6, 7))
    top.points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.73)])
    leg = _part(5, "vertical_stick", 0.0, 0.7, 0.04, (0.58, 0.5))
    # the desk's top and leg match first (a table); its cabinet is still beside its top
    names = [m.name for m in match_all([*armchair, top, leg], load_patterns(), 0.06)]
    assert "table" in names and "chair" not in names


def test_a_pattern_joining_an_unknown_one_is_named(tmp_path):
    bad = tmp_path / "joins.yaml"
    bad.write_text("patterns:\n  t:\n    joins: [sofa]\n    parts:\n"
                   "      top: {weight: 1}\n")
    with pytest.raises(ValueError,
                       match=r"joins\.yaml: pattern .t. joins unknown pattern .sofa."):
        RecognizeFurniture(patterns=str(bad))
    bad.write_text("patterns:\n  t:\n    without: [{near: back, where: {top: [1, 2]}}]\n"
                   "    parts:\n      top: {weight: 1}\n")
    with pytest.raises(ValueError, match=r"unknown role 'back'"):
        RecognizeFurniture(patterns=str(bad))

def test_a_shelf_is_boards_between_sides():
    def board(pid, z, xy=(0.0, 0.0)):
        p = _part(pid, "horizontal_strip", z - 0.01, z + 0.01, 0.8, xy)
        p.points = np.column_stack([np.linspace(-0.4, 0.4, 20), np.zeros(20),
                                    np.full(20, z)])
        return p

    sides = [_part(10 + i, "vertical_plane", 0.0, 1.6, 0.3, (x, 0.0), width=0.02)
             for i, x in enumerate((-0.41, 0.41))]
    boards = [board(i, z) for i, z in enumerate((0.3, 0.7, 1.1, 1.5))]
    matches = match_all([*boards, *sides], load_patterns(), 0.06)
    assert [(m.name, m.score) for m in matches] == [("shelf", 1.0)]
    one_side = match_all([*boards[:2], sides[0]], load_patterns(), 0.06)
    assert "shelf" not in [m.name for m in one_side]  # 0.5 < the shelf's threshold 0.6


FURNITURE = {  # builder, where, yaw, model, category
    "swivel": (office.swivel_chair, (-0.8, 1.7), 2.6, "swivel_chair", "chair"),
    "armchair": (office.armchair, (0.0, 1.9), 3.3, "armchair", "chair"),
    "stool": (office.stool, (0.75, 1.3), 0.0, "stool", "stool"),
    "round": (office.round_table, (-0.7, 2.4), 0.0, "table_round", "table"),
    "desk": (office.desk, (0.8, 2.6), 0.1, "desk", "table")}


def _furniture_scene(names: list[str]) -> Scene:
    """Furniture of ``FURNITURE`` as the office family builds it, seen from a
    TurtleBot-height camera."""
    objs = [families._obj("floor", [box_part(8, 8, 0.02)], translation(0, 0, -0.01),
                          [0.5, 0.5, 0.5], "support", "floor", "floor")]
    for i, name in enumerate(names):
        make, xy, yaw, model, category = FURNITURE[name]
        objs.append(families._obj(name, make(np.random.default_rng(i)),
                                  translation(*xy, 0) @ rot_z(yaw), [0.6, 0.5, 0.4],
                                  model=model, category=category))
    cam = Camera(pose=look_at((0, -0.6, 0.45), (0, 2.2, 0.35)).tolist())
    return Scene(camera=cam, objects=objs)


@pytest.mark.parametrize("names", [["swivel", "armchair", "stool"], ["round", "desk"]])
def test_swivel_chairs_armchairs_stools_round_tables_and_desks_are_recognized(names):
    scene = _furniture_scene(names)
    frame, _ = render_scene(scene, seed=4)
    _, _, _, parts = _pipeline(frame)
    objects = RecognizeFurniture().process(parts)["objects"]
    found = {}
    for obj in scene.objects[1:]:
        at = np.asarray(obj.pose)[:2, 3]
        reach = 0.8 if obj.name == "desk" else 0.45  # a desk is 1.2-1.6 m long
        found[obj.name] = [o.cls for o in objects
                           if np.linalg.norm(o.center[:2] - at) < reach]
    assert found == {name: [FURNITURE[name][4]] for name in names}, found
    assert len(objects) == len(names)


def test_pieces_of_one_board_are_merged_and_boards_at_other_heights_are_not():
    from cells.office.parts import merge_levels

    def strip(pid, x0, height):
        pts = np.column_stack([np.linspace(x0, x0 + 0.3, 20), np.full(20, 2.0),
                               np.full(20, height)])
        return FurniturePart(pid, "horizontal_strip", np.arange(20), pts.mean(axis=0), 0.3,
                             0.01, height - 0.01, height + 0.01, "plane", 1.0, pts)
    parts = [strip(0, 0.0, 0.72), strip(1, 0.4, 0.73), strip(2, 0.8, 0.45),
             strip(3, 1.5, 0.72)]
    groups = sorted(sorted(g) for g in merge_levels(parts, 0.03, 0.15, flat=0.06))
    assert groups == [[0, 1], [2], [3]]  # 10 cm apart: one top; a seat; 40 cm away


def test_a_far_part_of_few_points_is_kept_as_the_same_area_near_would_be():
    from cells.office.parts import PartParams, extract_parts, smallest_part
    from cells.office.structure import Structure
    from cells.segmentation.range_planes import PlaneSegments
    assert smallest_part(np.array([1.5, 2.0]), 15, 2.5) == 15  # near: min_size
    assert smallest_part(np.array([5.0]), 15, 2.5) == 5  # 15 × (2.5 / 5)², at least 5
    assert smallest_part(np.array([5.0]), 15, 0.0) == 15  # off
    # a leg 3.8 m away: a stick of 8 points, 3 cm apart, 0.1–0.31 m above the floor
    # (camera frame: x right, y down, z forward; the camera 0.9 m above the floor)
    points = np.full((20, 20, 3), np.nan, np.float32)
    points[5:13, 10] = np.column_stack([np.zeros(8), 0.9 - np.linspace(0.1, 0.31, 8),
                                        np.full(8, 3.8)])
    to_world = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0.9], [0, 0, 0, 1]])
    rest = np.isfinite(points[..., 2])
    structure = Structure(to_world, True, np.zeros_like(rest), np.zeros_like(rest), rest, [])
    planes = PlaneSegments(np.zeros(rest.shape, np.int32))
    kept = extract_parts(points, planes, structure, PartParams(size_depth=2.5)).parts
    assert [(p.kind, len(p.pixels)) for p in kept] == [("vertical_stick", 8)]
    assert not extract_parts(points, planes, structure, PartParams()).parts
