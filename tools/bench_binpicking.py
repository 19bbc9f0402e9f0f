"""graphs/bin_picking.yaml on PCL's correspondence-grouping pair (milk carton model in a
Kinect scene), side by side with ../shared/tools/pcl_peer's C++ SHOT pipeline.

The model goes into a fresh model database (``graphkit models add``); the graph then runs
``--repeat`` times on the scene. Our time is the sum of the cells' times for the frame,
source and sinks excluded, with the model's features computed on the first run (``cold``)
and read from the database afterwards (``median``); PCL's is its ``total`` (model and
scene processing, I/O excluded), median over the same number of repeats, run in between.
The check of the result: the detections, and the share of the milk model's points within
5 mm of the scene under the detected pose. ``--json`` prints one JSON object last with
``median_ms``, ``cold_ms``, ``pcl_median_ms`` (null without the peer), ``detections``,
``milk_found`` and ``inlier_share``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from data_paths import real_data
from scipy.spatial import cKDTree

from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
DATA = real_data("pcl")
PEER = Path("/tmp/pcl_peer_build/recognize_pcl")
SKIP = {"kinect", "write", "log", "score"}


def run_ours(db: Path, scene: Path) -> tuple[float, list[Any]]:
    graph = load_graph(ROOT / "graphs" / "bin_picking.yaml", args={"models": str(db)},
                       overrides=["kinect.backend=pcd", f"kinect.path={scene}"])
    with tempfile.TemporaryDirectory() as out:
        result = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                           collect=["poses.detections"])
    ms = sum(t.total_ns for nid, t in result.stats.cells.items() if nid not in SKIP) * 1e-6
    return ms, result.collected["poses.detections"][0]


def inlier_share(model_points: np.ndarray, pose: np.ndarray, scene: np.ndarray,
                 within: float = 0.005) -> float:
    moved = model_points @ pose[:3, :3].T + pose[:3, 3]
    d, _ = cKDTree(scene).query(moved)
    return float(np.mean(d < within))


def run_pcl(model: Path, scene: Path, repeat: int) -> float | None:
    if not PEER.exists():
        return None
    done = subprocess.run([str(PEER), str(model), str(scene), "--repeat", str(repeat)],
                          capture_output=True, text=True, timeout=600)
    return float(json.loads(done.stdout)["times_ms"]["total"]) if done.returncode == 0 \
        else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=DATA / "milk.pcd")
    parser.add_argument("--scene", type=Path,
                        default=DATA / "milk_cartoon_all_small_clorox.pcd")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    from cells.io.pcd import read_pcd
    from cells.models.db import ModelDB
    from cells.models.model import load_model_file
    with tempfile.TemporaryDirectory() as tmp:
        db_path = Path(tmp) / "models.sqlite"
        db = ModelDB(db_path)
        model = load_model_file("milk", opts.model)
        db.add(model)
        db.close()
        cold, detections = run_ours(db_path, opts.scene)
        ours, pcl = [], []
        for _ in range(opts.repeat):
            ours.append(run_ours(db_path, opts.scene)[0])
        pcl_ms = run_pcl(opts.model, opts.scene, opts.repeat)
    scene = read_pcd(opts.scene).finite().points.reshape(-1, 3).astype(np.float64)
    milk = [d for d in detections if d.model == "milk"]
    share = inlier_share(model.points, milk[0].pose, scene) if milk else 0.0
    out = {"median_ms": statistics.median(ours), "cold_ms": cold, "pcl_median_ms": pcl_ms,
           "detections": len(detections), "milk_found": len(milk), "inlier_share": share,
           "ratio_vs_pcl": (pcl_ms / statistics.median(ours)) if pcl_ms else None}
    print(f"milk scene: {len(milk)} milk carton(s) found, {share:.1%} of the model's points "
          f"within 5 mm of the scene; ours {out['median_ms']:.0f} ms (cold {cold:.0f} ms), "
          + (f"PCL C++ {pcl_ms:.0f} ms" if pcl_ms else "PCL peer not built"))
    if opts.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
