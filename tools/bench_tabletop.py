"""Milliseconds per 640×480 frame of graphs/tabletop.yaml against Open3D and PCL, one run.

On the same organized PCD frames (default: the ten mOSD scenes), measured side by side:

* ``median_ms`` — the graph's processing per frame: every cell but the source (file
  reading) and the sinks (file writing), summed per frame from graphkit's per-cell timing;
* ``open3d_median_ms`` — a plain Open3D script as a user would write it, from the loaded
  cloud: voxel_down_sample(0.005) → remove_statistical_outlier(20, 2.0) →
  segment_plane(0.01, 3, 200) → cluster_dbscan(0.02, 10) on the rest;
* ``pcl_median_ms`` / ``pcl_organized_median_ms`` — ../shared/tools/pcl_peer's
  ``tabletop_pcl`` and ``organized_seg_pcl`` (C++, stage times without I/O, median of
  ``--repeat``), when built (``../shared/tools/pcl_peer/build.sh``); null otherwise.

Ratios above 1 mean the graph is faster. ``--json`` prints one JSON object last.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from data_paths import real_data

from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
MOSD = real_data("mosd")
PCL_BUILD = Path("/tmp/pcl_peer_build")


def graph_times(files: list[Path], rounds: int) -> list[float]:
    """Per-frame processing ms of the table-top graph (source and sinks excluded)."""
    graph = load_graph(ROOT / "graphs" / "tabletop.yaml", overrides=[
        "kinect.backend=pcd", "kinect.path=" + json.dumps([str(f) for f in files] * rounds)])
    processing = [nid for nid, n in graph.nodes.items()
                  if n.cls.inputs and n.cls.outputs]  # not sources, not sinks
    with tempfile.TemporaryDirectory() as out:
        result = SequentialScheduler().run(graph, context=RunContext(out))
    samples = [result.stats.cells[nid].samples for nid in processing]
    frames = min(len(s) for s in samples)
    per_frame = [sum(s[i] for s in samples) * 1e-6 for i in range(frames)]
    return per_frame[len(files):] if rounds > 1 else per_frame  # first round: warm-up


def open3d_times(files: list[Path], rounds: int) -> list[float]:
    from cells.o3d import open3d as o3d
    clouds = [o3d.io.read_point_cloud(str(f), remove_nan_points=True) for f in files]
    times = []
    for r in range(rounds):
        for pc in clouds:
            t0 = time.perf_counter()
            down = pc.voxel_down_sample(0.005)
            down, _ = down.remove_statistical_outlier(20, 2.0)
            _, inliers = down.segment_plane(0.01, 3, 200)
            rest = down.select_by_index(inliers, invert=True)
            rest.cluster_dbscan(0.02, 10)
            if r:  # first round: warm-up
                times.append((time.perf_counter() - t0) * 1e3)
    return times


def pcl_times(program: str, files: list[Path], repeat: int) -> list[float] | None:
    exe = PCL_BUILD / program
    if not exe.exists():
        return None
    times = []
    with tempfile.TemporaryDirectory() as out:
        for f in files:
            proc = subprocess.run([str(exe), str(f), str(Path(out) / f.name), "--repeat",
                                   str(repeat)], capture_output=True, text=True, check=False)
            if proc.returncode not in (0, 3):
                raise SystemExit(f"{program} failed on {f}: {proc.stderr.strip()[:300]}")
            times.append(float(json.loads(proc.stdout)["times_ms"]["total"]))
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path, help="organized PCD frames "
                        "(default: the mOSD scenes)")
    parser.add_argument("--rounds", type=int, default=4, help="passes over the frames")
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    files = opts.files or sorted(MOSD.glob("learn*.pcd"))
    if not files:
        raise SystemExit(f"no frames: pass PCD files, or put learn*.pcd in {MOSD}")
    ours = graph_times(files, opts.rounds)
    o3d_t = open3d_times(files, opts.rounds)
    pcl = pcl_times("tabletop_pcl", files, opts.rounds)
    pcl_org = pcl_times("organized_seg_pcl", files, opts.rounds)
    med = statistics.median
    result = {"median_ms": med(ours), "open3d_median_ms": med(o3d_t),
              "pcl_median_ms": med(pcl) if pcl else None,
              "pcl_organized_median_ms": med(pcl_org) if pcl_org else None,
              "frames": len(files), "rounds": opts.rounds}
    result["speedup_vs_open3d"] = result["open3d_median_ms"] / result["median_ms"]
    for key in ("pcl", "pcl_organized"):
        v = result[f"{key}_median_ms"]
        result[f"speedup_vs_{key}"] = v / result["median_ms"] if v else None
    print(f"{'pipeline':<28}{'median ms/frame':>16}{'ours faster by':>16}")
    print(f"{'graphs/tabletop.yaml':<28}{result['median_ms']:>16.1f}{'':>16}")
    for label, key in (("Open3D script", "open3d"), ("PCL tabletop_pcl (C++)", "pcl"),
                       ("PCL organized_seg_pcl (C++)", "pcl_organized")):
        v = result[f"{key}_median_ms"]
        if v is None:
            print(f"{label:<28}{'not built':>16}")
        else:
            print(f"{label:<28}{v:>16.1f}{result[f'speedup_vs_{key}']:>15.2f}x")
    print(f"({len(files)} frames × {opts.rounds} rounds; source and sinks excluded; "
          f"PCL {'found' if shutil.which(str(PCL_BUILD / 'tabletop_pcl')) else 'absent'})")
    if opts.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
