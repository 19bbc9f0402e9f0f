"""Both bin-picking graphs (bin_picking.yaml, SHOT; bin_picking_ppf.yaml, point-pair
voting) on PCL's correspondence-grouping pair (milk carton model in a Kinect scene), side
by side with ../shared/tools/pcl_peer's C++ SHOT pipeline.

The model goes into a fresh model database (``graphkit models add``); each graph then
runs ``--repeat`` times on the scene, in turns. Our time is the sum of the cells' times for the frame,
source and sinks excluded, with the model's features computed on the first run (``cold``)
and read from the database afterwards (``median``); PCL's is its ``total`` (model and
scene processing, I/O excluded), median over the same number of repeats, run in between.
The check of the result: the detections, and the share of the milk model's points within
5 mm of the scene under the detected pose. ``--json`` prints one JSON object last with
``pcl_median_ms`` (null without the peer) and per graph (``graphs``) ``median_ms``,
``cold_ms``, ``detections``, ``milk_found``, ``inlier_share`` and ``pcl_over_ours``
(above 1: ours is faster); the top-level ``median_ms`` … ``inlier_share`` are
bin_picking.yaml's.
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


GRAPHS = {"bin_picking": "poses.detections",  # graph → the port of its detections
          "bin_picking_ppf": "poses/select.detections"}


def run_ours(graph_name: str, db: Path, scene: Path) -> tuple[float, list[Any]]:
    port = GRAPHS[graph_name]
    graph = load_graph(ROOT / "graphs" / f"{graph_name}.yaml", args={"models": str(db)},
                       overrides=["kinect.backend=pcd", f"kinect.path={scene}"])
    with tempfile.TemporaryDirectory() as out:
        result = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                           collect=[port])
    ms = sum(t.total_ns for nid, t in result.stats.cells.items() if nid not in SKIP) * 1e-6
    return ms, result.collected[port][0]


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
        found: dict[str, dict[str, Any]] = {}
        for name in GRAPHS:
            cold, detections = run_ours(name, db_path, opts.scene)
            found[name] = {"cold_ms": cold, "detections": detections, "ms": []}
        for _ in range(opts.repeat):  # the graphs in turns, so load falls on both alike
            for name in GRAPHS:
                found[name]["ms"].append(run_ours(name, db_path, opts.scene)[0])
        pcl_ms = run_pcl(opts.model, opts.scene, opts.repeat)
    scene = read_pcd(opts.scene).finite().points.reshape(-1, 3).astype(np.float64)
    out: dict[str, Any] = {"pcl_median_ms": pcl_ms, "graphs": {}}
    for name, f in found.items():
        milk = [d for d in f["detections"] if d.model == "milk"]
        share = inlier_share(model.points, milk[0].pose, scene) if milk else 0.0
        median = statistics.median(f["ms"])
        out["graphs"][name] = {
            "median_ms": median, "cold_ms": f["cold_ms"], "detections": len(f["detections"]),
            "milk_found": len(milk), "inlier_share": share,
            "pcl_over_ours": (pcl_ms / median) if pcl_ms else None}
        print(f"{name}: {len(milk)} milk carton(s) found, {share:.1%} of the model's points "
              f"within 5 mm of the scene; {median:.0f} ms (cold {f['cold_ms']:.0f} ms)"
              + (f", PCL C++ {pcl_ms:.0f} ms: ours {pcl_ms / median:.2f}× PCL's speed"
                 if pcl_ms else ", PCL peer not built"))
    out.update({k: out["graphs"]["bin_picking"][k] for k in
                ("median_ms", "cold_ms", "detections", "milk_found", "inlier_share")})
    if opts.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
