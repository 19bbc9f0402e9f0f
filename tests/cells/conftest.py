"""Fixtures for cell tests: the real data the tests carry and small synthetic scenes."""

from pathlib import Path

import numpy as np
import pytest

from cells.sim.scene import Camera, Scene, SceneObject, box_part, look_at, translation

# The small real files the tests need, carried in the repository (tests/data/README.md).
DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


def facing_scene(distance: float, box: tuple[float, float, float] | None = None,
                 box_distance: float = 1.0, width: int = 640, height: int = 480) -> Scene:
    """A camera at the origin looking along world +y at a wall ``distance`` m away, with
    an optional box (x, y, z extents) centred in front of it at ``box_distance``."""
    camera = Camera(pose=look_at((0, 0, 1.0), (0, 1.0, 1.0)).tolist(), width=width,
                    height=height)
    wall = SceneObject(name="wall", role="support", parts=[box_part(20, 0.05, 20)],
                       pose=translation(0, distance + 0.025, 1.0).tolist())
    objects = [wall]
    if box is not None:
        sx, sy, sz = box
        objects.append(SceneObject(name="box", parts=[box_part(sx, sy, sz)],
                                   pose=translation(0, box_distance + sy / 2, 1.0).tolist()))
    return Scene(camera=camera, objects=objects)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)

