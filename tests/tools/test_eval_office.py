"""tools/eval_office.py's chair protocol: a chair the sensor returned next to no depth for
is counted apart, not against recall."""

import importlib.util
from types import SimpleNamespace

import numpy as np

from tests.conftest import REPO


def _tool():
    spec = importlib.util.spec_from_file_location("eval_office", REPO / "tools" /
                                                  "eval_office.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _truth(returned: list[int]):
    """Two chairs 2 m apart, both fully in view with 4000 pixels noise-free; the sensor
    returned ``returned`` of them."""
    labels = np.zeros((100, 100), np.int32)
    labels.reshape(-1)[:returned[0]] = 2
    labels.reshape(-1)[5000:5000 + returned[1]] = 3
    chair = {"kind": "box", "size": [0.5, 0.5, 0.9], "offset": np.eye(4).tolist()}
    scene_objects, objects = [], []
    for i, x in enumerate((0.0, 2.0)):
        pose = np.eye(4)
        pose[0, 3] = x
        scene_objects.append({"role": "object", "pose": pose.tolist(), "parts": [chair],
                              "reflectance": 0.2 if i else 1.0})
        objects.append(SimpleNamespace(category="chair", model="chair", pixels=4000,
                                       visible_fraction=1.0, mesh=None, label=2 + i))
    return SimpleNamespace(scene={"objects": scene_objects, "camera": {}}, objects=objects,
                           labels=labels)


def test_a_chair_the_sensor_barely_saw_is_not_required_but_still_counted_apart():
    tool = _tool()
    found_first = [SimpleNamespace(cls="chair", score=1.0, center=np.array([0.0, 0.0, 0.4]))]
    kinds: dict = {}
    # the dark chair returned 300 of its 4000 pixels: under --min-pixels (1500)
    required, found, reported, correct, unseen, unseen_found = tool.chair_counts(
        found_first, _truth([4000, 300]), 1500, 0.35, kinds)
    assert (required, found, reported, correct, unseen, unseen_found) == (1, 1, 1, 1, 1, 0)
    assert kinds["surface:matte"] == {"required": 1, "found": 1}
    assert "surface:dark" not in kinds
    # seen well, the dark chair is required, and missed
    required, found, *_ = tool.chair_counts(found_first, _truth([4000, 3000]), 1500, 0.35)
    assert (required, found) == (2, 1)
