"""Write a simulated dataset: organized PCD frames with labels and color, plus JSON truth.

Usage: ``python tools/make_dataset.py FAMILY N OUT/ [--seed S] [--frames-per-scene K]``.
Scene k is ``FAMILY`` generated from seed ``S + k``; the folder reads back with
``--set kinect.backend=dataset --set kinect.path=OUT``. ``--json`` prints a summary object
as the last line (keys: ``family``, ``count``, ``seconds``, ``out``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from cells.sim.dataset import write_frame, write_manifest
from cells.sim.families import FAMILIES
from cells.sim.kinect_model import KinectNoise
from cells.sources.sim import SimSource


def make_dataset(family: str, count: int, out: Path, seed: int = 0,
                 frames_per_scene: int = 1, noise: KinectNoise | None = None) -> dict:
    """Render ``count`` frames of ``family`` into ``out``; returns the manifest."""
    noise = noise or KinectNoise()
    scenes = -(-count // frames_per_scene)
    source = SimSource(family, seed, scenes, frames_per_scene, noise)
    source.open()
    out.mkdir(parents=True, exist_ok=True)
    visible = []
    for i in range(count):
        sample = source.read(i)
        write_frame(out, i, sample.frame, sample.truth)
        visible += [o.visible_fraction for o in sample.truth.objects]
    info = {"family": family, "seed": seed, "count": count,
            "frames_per_scene": frames_per_scene, "noise": noise.model_dump(),
            "objects": len(visible),
            "mean_visible_fraction": float(np.mean(visible)) if visible else None}
    write_manifest(out, info)
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("family", choices=sorted(FAMILIES))
    parser.add_argument("count", type=int)
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames-per-scene", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    if opts.count < 1 or opts.frames_per_scene < 1:
        parser.error("count and --frames-per-scene must be >= 1")
    t0 = time.perf_counter()
    info = make_dataset(opts.family, opts.count, opts.out, opts.seed, opts.frames_per_scene)
    seconds = time.perf_counter() - t0
    print(f"wrote {opts.count} {opts.family} frames to {opts.out} in {seconds:.1f} s "
          f"({info['objects']} objects)")
    if opts.json:
        print(json.dumps({"family": opts.family, "count": opts.count, "seconds": seconds,
                          "out": str(opts.out)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
