"""Time to render one simulated 640×480 Kinect frame with every effect of the error model.

Three figures, medians over frames of several table-top scenes, measured in one run:

* ``median_ms`` — a frame of a prepared scene from a new viewpoint: primary ray cast,
  incidence angles, shading, projector shadows, and all noise effects (what a moving
  camera costs per frame);
* ``static_median_ms`` — another noisy frame of the same scene and camera (the noise-free
  cast is reused: what ``frames_per_scene > 1`` costs);
* ``cold_median_ms`` — including building the scene's meshes and ray-casting structure.

``--json`` prints one JSON object as the last line with those keys.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from cells.sim.families import make_scene
from cells.sim.kinect_model import KinectNoise
from cells.sim.render import SceneRenderer


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=5)
    parser.add_argument("--frames", type=int, default=10, help="frames per scene")
    parser.add_argument("--family", default="tabletop")
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    noise = KinectNoise()
    SceneRenderer(make_scene(opts.family, 0)).render(noise, np.random.default_rng(0))  # warm
    moving, static, cold = [], [], []
    for k in range(opts.scenes):
        scene = make_scene(opts.family, 100 + k)
        t0 = time.perf_counter()
        renderer = SceneRenderer(scene)
        renderer.render(noise, np.random.default_rng(k), truth=False)
        cold.append(time.perf_counter() - t0)
        for j in range(opts.frames):
            rng = np.random.default_rng([k, j])
            renderer.reset()  # a new viewpoint: nothing of the last cast is reusable
            t0 = time.perf_counter()
            renderer.render(noise, rng, truth=False)
            moving.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            renderer.render(noise, rng, truth=False)
            static.append(time.perf_counter() - t0)
    result = {name: 1e3 * statistics.median(v) for name, v in
              (("median_ms", moving), ("static_median_ms", static), ("cold_median_ms", cold))}
    result.update({"frames": len(moving), "width": 640, "height": 480,
                   "family": opts.family})
    print(f"{opts.family} 640x480, all effects: {result['median_ms']:.1f} ms per frame "
          f"(new viewpoint), {result['static_median_ms']:.1f} ms (same viewpoint), "
          f"{result['cold_median_ms']:.1f} ms (new scene) — medians over {len(moving)} frames")
    if opts.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
