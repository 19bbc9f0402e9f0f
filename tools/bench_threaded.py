"""Throughput of the threaded scheduler against the sequential one, side by side.

The graph is a depth-image pipeline whose work releases the GIL (scipy.ndimage filters on
640×480 float32 images): a source of depth images, two branches (Gaussian smoothing, box
filter; each then a Sobel gradient magnitude) and a join reducing both to one number. Both
schedulers run the same frames, alternating, ``--repeats`` times; the speed-up is the
ratio of median throughputs, and the outputs are compared frame by frame. With
``--tabletop N`` the table-top graph over N simulated frames is measured as well.
``--json`` prints one JSON object last with ``speedup``, ``identical``,
``sequential_fps`` and ``threaded_fps`` (and ``tabletop_speedup``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from graphkit import Cell, GraphBuilder, Input, Output, Params, RunContext, load_graph
from graphkit.cell import EndOfStream
from graphkit.schedulers import SequentialScheduler, ThreadedScheduler

ROOT = Path(__file__).resolve().parents[1]


class DepthImages(Cell):
    """Emit ``count`` seeded 480×640 float32 depth images (metres), cheaply."""

    outputs = (Output("depth", np.ndarray, "(480, 640) float32 m"),)

    class Params(Params):
        count: int = 40

    def start(self) -> None:
        rng = np.random.default_rng(0)
        self._pool = [(1.0 + rng.random((480, 640))).astype(np.float32) for _ in range(4)]
        self._i = 0

    def process(self) -> dict[str, Any]:
        if self._i >= self.params.count:
            raise EndOfStream
        self._i += 1
        return {"depth": self._pool[self._i % 4] * (1 + 0.01 * self._i)}


class Smooth(Cell):
    """Gaussian smoothing (sigma in pixels)."""

    inputs = (Input("depth", np.ndarray, "(H, W) float32"),)
    outputs = (Output("depth", np.ndarray, "(H, W) float32"),)

    class Params(Params):
        sigma: float = 3.0

    def process(self, depth: np.ndarray) -> dict[str, Any]:
        return {"depth": ndimage.gaussian_filter(depth, self.params.sigma)}


class Gradient(Cell):
    """Sobel gradient magnitude."""

    inputs = (Input("depth", np.ndarray, "(H, W) float32"),)
    outputs = (Output("grad", np.ndarray, "(H, W) float32"),)

    def process(self, depth: np.ndarray) -> dict[str, Any]:
        return {"grad": np.hypot(ndimage.sobel(depth, 0), ndimage.sobel(depth, 1))}


class Box(Cell):
    """Box (mean) filter of ``size`` pixels."""

    inputs = (Input("depth", np.ndarray, "(H, W) float32"),)
    outputs = (Output("depth", np.ndarray, "(H, W) float32"),)

    class Params(Params):
        size: int = 9

    def process(self, depth: np.ndarray) -> dict[str, Any]:
        return {"depth": ndimage.uniform_filter(depth, self.params.size)}


class Join(Cell):
    """Sum of the two gradient images, reduced to one number per frame."""

    inputs = (Input("a", np.ndarray, "(H, W)"), Input("b", np.ndarray, "(H, W)"))
    outputs = (Output("total", float, "sum of both images"),)

    def process(self, a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
        return {"total": float(a.sum(dtype=np.float64) + b.sum(dtype=np.float64))}


def image_graph(frames: int) -> Any:
    return (GraphBuilder("images").add("src", DepthImages, count=frames)
            .add("smooth", Smooth).add("grad_a", Gradient)
            .add("box", Box).add("grad_b", Gradient)
            .add("join", Join, discard=["total"])
            .connect("src.depth", "smooth.depth", "box.depth")
            .connect("smooth.depth", "grad_a.depth").connect("box.depth", "grad_b.depth")
            .connect("grad_a.grad", "join.a").connect("grad_b.grad", "join.b").build())


def throughput(scheduler: Any, graph: Any, collect: list[str], frames: int | None = None
               ) -> tuple[float, Any]:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = scheduler.run(graph, frames=frames, collect=collect,
                               context=RunContext(out, graph.name))
        elapsed = time.perf_counter() - t0
    return result.iterations / elapsed, result


def side_by_side(graph: Any, collect: list[str], repeats: int, threads: int,
                 frames: int | None = None) -> dict[str, Any]:
    seq_fps, thr_fps, identical = [], [], True
    for _ in range(repeats):
        fs, rs = throughput(SequentialScheduler(), graph, collect, frames)
        ft, rt = throughput(ThreadedScheduler(threads=threads), graph, collect, frames)
        seq_fps.append(fs)
        thr_fps.append(ft)
        identical &= _same(rs.collected, rt.collected)
    s, t = statistics.median(seq_fps), statistics.median(thr_fps)
    return {"sequential_fps": s, "threaded_fps": t, "speedup": t / s,
            "identical": bool(identical), "frames": rs.iterations}


def _same(a: dict[str, list[Any]], b: dict[str, list[Any]]) -> bool:
    if a.keys() != b.keys():
        return False
    for name in a:
        if len(a[name]) != len(b[name]):
            return False
        for x, y in zip(a[name], b[name]):
            if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
                if not np.array_equal(x, y):
                    return False
            elif x != y:
                return False
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--tabletop", type=int, default=0, metavar="N",
                        help="also the table-top graph over N simulated frames")
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    out = side_by_side(image_graph(opts.frames), ["join.total"], opts.repeats,
                       opts.threads)
    print(f"image pipeline, {out['frames']} frames, {opts.threads} threads: sequential "
          f"{out['sequential_fps']:.1f} fps, threaded {out['threaded_fps']:.1f} fps, "
          f"speed-up {out['speedup']:.2f}, identical outputs: {out['identical']}")
    if opts.tabletop:
        graph = load_graph(ROOT / "graphs" / "tabletop.yaml",
                           overrides=[f"kinect.scenes={opts.tabletop}"])
        tt = side_by_side(graph, ["full_labels.labels"], 1, opts.threads)
        out["tabletop_speedup"] = tt["speedup"]
        out["tabletop_identical"] = tt["identical"]
        print(f"tabletop, {tt['frames']} frames: sequential {tt['sequential_fps']:.1f} fps, "
              f"threaded {tt['threaded_fps']:.1f} fps, speed-up {tt['speedup']:.2f}, "
              f"identical outputs: {tt['identical']}")
    if opts.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
