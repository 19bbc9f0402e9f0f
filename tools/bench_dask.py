"""Scaling of graphs/tabletop.yaml over simulated frames on a local Dask cluster.

Runs the same ``--frames`` simulated table-top frames with 1 and with 2 worker processes
(each cluster warmed up first: workers import their libraries and build the graph once),
in one run. Efficiency = T(1 worker) / (2 × T(2 workers)); 1.0 is perfect scaling.
``--json`` prints one JSON object last with ``t1_s``, ``t2_s`` and ``efficiency``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from graphkit import RunContext, load_graph
from graphkit.schedulers.dask_scheduler import DaskScheduler

ROOT = Path(__file__).resolve().parents[1]


def timed(workers: int, frames: int) -> float:
    from distributed import LocalCluster
    graph = load_graph(ROOT / "graphs" / "tabletop.yaml",
                       overrides=[f"kinect.scenes={frames}", "kinect.seed=2000"])
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, tempfile.TemporaryDirectory() as d:
        scheduler = DaskScheduler(address=cluster.scheduler_address, chunk=2)
        scheduler.run(graph, frames=2 * workers, context=RunContext(d))  # warm-up
        t0 = time.perf_counter()
        result = scheduler.run(graph, frames=frames, context=RunContext(d))
        elapsed = time.perf_counter() - t0
    assert result.iterations == frames, result.iterations
    return elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    t1 = timed(1, opts.frames)
    t2 = timed(2, opts.frames)
    eff = t1 / (2 * t2)
    print(f"{opts.frames} simulated table-top frames: 1 worker {t1:.1f} s, 2 workers "
          f"{t2:.1f} s: speed-up {t1 / t2:.2f}, efficiency {eff:.2f}")
    if opts.json:
        print(json.dumps({"t1_s": t1, "t2_s": t2, "efficiency": eff, "frames": opts.frames}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
