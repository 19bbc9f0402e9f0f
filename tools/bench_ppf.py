"""Side by side: the PPF bin-picking pipeline of this checkout against an earlier commit's,
on the same simulated bins, in one run.

    python tools/bench_ppf.py --baseline 93d338e          # the one-cell PPFPoses
    python tools/bench_ppf.py --baseline 93d338e --rounds 3 --scenes 10 --json

The baseline is checked out as a git worktree (``runs/bench-baseline-REV``) and each
version runs in its own interpreter, in turns (baseline, current, baseline, …), so the
machine's load falls on both alike. Per scene, *processing* is the sum of every cell's
time on that frame but the sources, ``PoseScore`` and the writers (as
``tools/eval_poses.py`` counts it); the first frame (start-up: tables, the acceptance
read) is left out of the median. ``--json`` prints one JSON object last with
``baseline_median_s``, ``current_median_s`` and ``ratio`` (current / baseline).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GRAPH = "graphs/bin_picking_ppf.yaml"

# run inside one checkout: its own cells, graphkit and entry points (its pyproject)
CHILD = r"""
import json, sys, tempfile, tomllib
from importlib import import_module
sys.path.insert(0, ".")
from graphkit import RunContext, load_graph
from graphkit.registry import Registry
from graphkit.schedulers import SequentialScheduler
table = tomllib.load(open("pyproject.toml", "rb"))["project"]["entry-points"]["graphkit.cells"]
registry = Registry(entry_points_group=None)
for name, target in table.items():
    module, cls = target.split(":")
    registry.register(getattr(import_module(module), cls), name)
scenes, seed = int(sys.argv[1]), int(sys.argv[2])
graph = load_graph(sys.argv[3], registry=registry,
                   overrides=[f"kinect.scenes={scenes}", f"kinect.seed={seed}"])
with tempfile.TemporaryDirectory() as out:
    run = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                    collect=["score.metrics"])
skip = {"kinect", "library", "score", "write", "log"}
cells = {k: v for k, v in run.stats.cells.items()
         if k not in skip and graph.nodes[k].cls.inputs and graph.nodes[k].cls.outputs}
frames = [sum(f) * 1e-9 for f in zip(*(c.samples for c in cells.values()))]
metrics = [m for m in run.collected["score.metrics"] if isinstance(m, dict)]
print(json.dumps({"frames": frames, "found": sum(m["found"] for m in metrics),
                  "objects": sum(m["objects"] for m in metrics),
                  "correct": sum(m["correct"] for m in metrics),
                  "detections": sum(m["detections"] for m in metrics),
                  "cells": import_module("cells").__file__}))
"""


def worktree(rev: str) -> Path:
    """A checkout of ``rev`` beside the runs (made once)."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    path = ROOT / "runs" / f"bench-baseline-{sha}"
    if not path.exists():
        subprocess.run(["git", "worktree", "add", "--detach", str(path), sha], cwd=ROOT,
                       check=True, capture_output=True)
    return path


def measure(checkout: Path, scenes: int, seed: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(scenes), str(seed), GRAPH],
                         cwd=checkout, check=True, capture_output=True, text=True)
    found = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(found["cells"]).resolve().is_relative_to(checkout.resolve()):
        raise SystemExit(f"error: the run in {checkout} imported another checkout's cells "
                         f"({found['cells']})")
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="git revision to compare with")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=8000,
                    help="first bin (default 8000: the tuning bins, not the scored ones)")
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args(argv)
    if opts.rounds < 1 or opts.scenes < 2:
        ap.error("--rounds must be at least 1 and --scenes at least 2")
    base = worktree(opts.baseline)
    runs: dict[str, list[dict]] = {"baseline": [], "current": []}
    for r in range(opts.rounds):
        for name, checkout in (("baseline", base), ("current", ROOT)):
            runs[name].append(measure(checkout, opts.scenes, opts.seed))
            last = runs[name][-1]
            print(f"round {r + 1} {name}: median "
                  f"{statistics.median(last['frames'][1:]):.3f} s per scene", flush=True)
    result = {"baseline": opts.baseline, "scenes": opts.scenes, "rounds": opts.rounds,
              "seed": opts.seed}
    for name, rs in runs.items():
        frames = [t for run in rs for t in run["frames"][1:]]
        result[f"{name}_median_s"] = round(statistics.median(frames), 4)
        first = rs[0]
        result[f"{name}_recall"] = round(first["found"] / max(first["objects"], 1), 4)
        result[f"{name}_precision"] = round(first["correct"] / max(first["detections"], 1),
                                            4)
    result["ratio"] = round(result["current_median_s"] / result["baseline_median_s"], 3)
    print(f"median processing per scene: baseline {result['baseline_median_s']:.3f} s, "
          f"current {result['current_median_s']:.3f} s, ratio {result['ratio']:.2f} "
          f"(recall {result['baseline_recall']:.3f} → {result['current_recall']:.3f}, "
          f"precision {result['baseline_precision']:.3f} → "
          f"{result['current_precision']:.3f}, on bins {opts.seed}..)")
    if opts.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
