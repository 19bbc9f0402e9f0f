"""``bin_wide``: bins as cells on a shop floor have them, for evaluation only.

The ``bin`` family looks straight down from 1.0–1.2 m at matte parts in a matte bin; this
one keeps its piles (the same drop, the same part models, or a database's) and varies what
that held fixed (Tobin et al., "Domain Randomization for Transferring Deep Neural Networks
from Simulation to the Real World", IROS 2017):

- the camera 0.8–1.5 m above the floor, up to 25° off the vertical towards any side,
  turned any way about its axis, aimed at the bin give or take 3 cm;
- dark parts (black anodized, ``reflectance`` 0.15–0.4) on a fifth of the models and
  glossy ones (machined metal, ``shiny``: they glare where they face the camera) on a
  third; a dark bin on a third of the scenes;
- 0.8–1.3× the error model's noise.

Metres, radians, z up; the bin floor is the support (label 1).
"""

from __future__ import annotations

import numpy as np

from cells.sim.scene import Camera, Scene, look_at, rot_z

WIDE_NOISE = (0.8, 1.3)


def widen_bin(scene: Scene, seed: int) -> Scene:
    """A ``bin`` family scene (its pile of ``seed``) seen and lit as the module doc says:
    the ``bin_wide`` scene of ``seed``, for evaluation only."""
    rng = np.random.default_rng([seed, 13])
    height, tilt = rng.uniform(0.8, 1.5), np.radians(rng.uniform(0, 25))
    heading = rng.uniform(0, 2 * np.pi)
    aim = np.array([*rng.uniform(-0.03, 0.03, 2), 0.0])
    reach = height * np.tan(tilt)
    eye = aim + [reach * np.cos(heading), reach * np.sin(heading), height]
    up = (np.cos(heading + np.pi), np.sin(heading + np.pi), 0.0) if tilt > 1e-3 else \
        (0.0, 1.0, 0.0)
    pose = look_at(eye, aim, up=up)
    pose[:3, :3] = pose[:3, :3] @ rot_z(rng.uniform(0, 2 * np.pi))[:3, :3]
    models = sorted({o.model for o in scene.objects if o.role == "object"})
    finish = {m: ("dark" if (d := rng.random()) < 0.2 else "glossy" if d < 0.53 else "matte")
              for m in models}
    for obj in scene.objects:
        if obj.role == "object" and finish[obj.model] == "dark":
            obj.reflectance = float(rng.uniform(0.15, 0.4))
            obj.color = [c * 0.3 for c in obj.color]
        elif obj.role == "object" and finish[obj.model] == "glossy":
            obj.shiny = True
    if rng.random() < 1 / 3:
        for obj in scene.objects:
            if obj.category == "bin":
                obj.reflectance = float(rng.uniform(0.2, 0.5))
    return scene.model_copy(update={"family": "bin_wide", "camera": Camera(pose=pose.tolist()),
                                    "noise_scale": float(rng.uniform(*WIDE_NOISE))})
