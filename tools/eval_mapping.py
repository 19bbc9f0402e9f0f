"""Registration drift and OctoMap accuracy of graphs/mapping.yaml on the simulated office
tour (a robot driving once round a room with drifting odometry).

Drift: distance between the registered and the true camera position, at the last frame
(``drift_m``) and at worst (``max_error_m``), beside the odometry's own (``odometry_*``).
Mapping: the true observed surface is every noise-free depth pixel of every frame put in
the world by the true poses; an occupied cell is correct when its centre lies within
``--tolerance`` (2.5 cm) of that surface (precision), and the surface is found where an
occupied centre lies within the same distance (recall, over the true points thinned to
one per centimetre cell, so every square centimetre counts once — comparing cells with
cells would hinge on which side of a cell boundary a wall happens to lie). ``--json`` ends with one JSON object with those keys.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from graphkit import RunContext, load_graph
from graphkit.progress import progress
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]


def true_surface(truths: list[Any], stride: int = 2) -> np.ndarray:
    """(N, 3) world points of the noise-free depth of every frame, true poses."""
    from cells.types import Intrinsics
    out = []
    for t in truths:
        cam = t.scene["camera"]
        k = Intrinsics(cam["width"], cam["height"], cam["focal"], cam["focal"],
                       (cam["width"] - 1) / 2, (cam["height"] - 1) / 2)
        pts = (k.pixel_rays() * t.ideal_depth[..., None])[::stride, ::stride].reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1) & (pts[:, 2] < 4.0)]
        out.append(pts @ t.camera_pose[:3, :3].T + t.camera_pose[:3, 3])
    return np.concatenate(out)


def evaluate(seed: int, frames: int, tolerance: float, sets: list[str]) -> dict[str, Any]:
    graph = load_graph(ROOT / "graphs" / "mapping.yaml", overrides=[
        f"kinect.seed={seed}", f"kinect.frames_per_scene={frames}", *sets])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with progress(None, "frames") as step:
            result = SequentialScheduler().run(
                graph, context=RunContext(tmp, graph.name),
                collect=["register.pose", "kinect.frame", "kinect.truth", "octomap.map"],
                on_frame=step)
        wall = time.perf_counter() - t0
    poses = result.collected["register.pose"]
    odom = [f.pose for f in result.collected["kinect.frame"]]
    truths = result.collected["kinect.truth"]
    err = [float(np.linalg.norm(p[:3, 3] - t.camera_pose[:3, 3])) for p, t in zip(poses, truths)]
    odo = [float(np.linalg.norm(o[:3, 3] - t.camera_pose[:3, 3])) for o, t in zip(odom, truths)]
    occupied = result.collected["octomap.map"][-1].occupied_centers()
    surface = true_surface(truths)
    res = result.collected["octomap.map"][-1].resolution
    _, first = np.unique(np.floor(surface / 0.01).astype(np.int64), axis=0,
                         return_index=True)
    thinned = surface[first]
    cells = np.unique(np.floor(surface / res).astype(np.int64), axis=0)
    d_occ, _ = cKDTree(surface).query(occupied, distance_upper_bound=tolerance)
    d_true, _ = cKDTree(occupied).query(thinned, distance_upper_bound=tolerance)
    stats = result.stats.cells
    return {"frames": len(poses), "drift_m": err[-1], "max_error_m": max(err),
            "odometry_drift_m": odo[-1], "odometry_max_error_m": max(odo),
            "occupied_precision": float(np.isfinite(d_occ).mean()),
            "occupied_recall": float(np.isfinite(d_true).mean()),
            "occupied_cells": len(occupied), "surface_cells": len(cells),
            "resolution": res, "ms_per_frame": {k: stats[k].total_ns * 1e-6 / len(poses)
                                               for k in ("register", "octomap")},
            "seconds": wall}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--tolerance", type=float, default=0.025)
    parser.add_argument("--set", dest="sets", action="append", default=[])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--results", action="store_true", help="also write the JSON "
                        "result, stamped, to docs/results/ (the figures the docs cite)")
    opts = parser.parse_args(argv)
    r = evaluate(opts.seed, opts.frames, opts.tolerance, opts.sets)
    print(f"{r['frames']} frames: registered position error {100 * r['drift_m']:.1f} cm "
          f"at the end, {100 * r['max_error_m']:.1f} cm at worst (odometry alone: "
          f"{100 * r['odometry_drift_m']:.1f} / {100 * r['odometry_max_error_m']:.1f} cm)")
    print(f"map at {100 * r['resolution']:.1f} cm: occupied-cell precision "
          f"{r['occupied_precision']:.3f}, recall {r['occupied_recall']:.3f} "
          f"({r['occupied_cells']} occupied, {r['surface_cells']} true surface cells)")
    print("ms per frame: " + ", ".join(f"{k} {v:.0f}" for k, v in r["ms_per_frame"].items()))
    if opts.json:
        print(json.dumps(r))
    if opts.results:
        from results import save_results
        save_results("eval_mapping", r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
