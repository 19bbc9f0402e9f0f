"""Soak test: run graphs/tabletop.yaml for many iterations on a small frame and watch memory.

The frame is an mOSD scene reduced to 160×120 (every 4th row and column), played in a
loop through the ``pcd`` backend; sinks write as usual into a temporary folder that is
emptied every 200 frames (so the disk does not fill). Resident memory (``/proc/self/statm``)
is sampled every 250 iterations; growth is measured from the end of the warm-up.
``--json`` prints one JSON object last with ``iterations``, ``rss_warm_mb``,
``rss_end_mb``, ``rss_max_mb`` and ``growth`` (max after warm-up / at warm-up − 1).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from cells.io.pcd import read_pcd, write_pcd
from cells.types import PointCloud
from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT.parent / "shared" / "data" / "mosd" / "learn0.pcd"
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10_000)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--scene", type=Path, default=SCENE)
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        full = read_pcd(opts.scene)
        small = PointCloud(full.points[::4, ::4].copy(), full.colors[::4, ::4].copy())
        frame = write_pcd(Path(tmp) / "small.pcd", small)
        out = Path(tmp) / "out"
        graph = load_graph(ROOT / "graphs" / "tabletop.yaml", overrides=[
            "kinect.backend=pcd", f"kinect.path={frame}", "kinect.loop=true"])
        samples: list[tuple[int, float]] = []

        def on_frame(i: int) -> None:
            if i % 200 == 199 and out.exists():
                shutil.rmtree(out)
            if i % 250 == 0 or i == opts.iterations - 1:
                samples.append((i, rss_mb()))

        result = SequentialScheduler().run(graph, frames=opts.iterations,
                                           context=RunContext(out), on_frame=on_frame)
    warm = next(m for i, m in samples if i >= opts.warmup)
    after = [m for i, m in samples if i >= opts.warmup]
    report = {"iterations": result.iterations, "rss_warm_mb": warm,
              "rss_end_mb": after[-1], "rss_max_mb": max(after),
              "growth": max(after) / warm - 1, "samples": samples}
    print(f"{result.iterations} iterations of tabletop.yaml on a 160x120 frame: RSS "
          f"{warm:.1f} MB after {opts.warmup} warm-up iterations, {after[-1]:.1f} MB at the "
          f"end, max {max(after):.1f} MB: growth {100 * report['growth']:.2f} %")
    if opts.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
