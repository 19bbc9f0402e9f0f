"""Surface finishes of the wide families: dark and glossy objects, as a real Kinect meets
them (see ``kinect_model.infrared_dropout`` for what each does to the depth)."""

from __future__ import annotations

import numpy as np

from cells.sim.scene import SceneObject


def random_finish(rng: np.random.Generator, obj: SceneObject,
                  darkest: float = 0.15) -> SceneObject:
    """``obj`` given a finish: dark on a quarter of draws (infrared reflectance
    ``darkest``–0.4, its colour darkened; black fabric, dark plastic), glossy on a tenth
    (varnish, glossy plastic), else left matte."""
    draw = rng.random()
    if draw < 0.25:
        obj.reflectance = float(rng.uniform(darkest, 0.4))
        obj.color = [c * 0.25 for c in obj.color]
    elif draw < 0.35:
        obj.shiny = True
    return obj
