"""Per-cell dispatch cost of the sequential scheduler against a plain loop and dask.get.

Two graphs of 100 no-op cells each: a chain, and a 10x10 diamond lattice (each cell of a
layer reads two cells of the layer before). Three ways of running one iteration, measured
side by side in interleaved rounds (the machine is noisy; ratios are what count):

* floor: a plain Python loop calling the same ``process`` methods in topological order;
* graphkit: ``SequentialScheduler(timing=True)``;
* dask: ``dask.get`` (the synchronous scheduler) on the equivalent task graph, each task
  calling the same ``process`` method.

Overhead = (time per cell invocation) - (floor per invocation), in microseconds.
``--json`` prints one JSON object as the last line with ``overhead_us`` (worst graph,
timing on) and ``ratio_vs_dask`` (dask's overhead / ours, worst graph).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

from graphkit import Cell, GraphBuilder, Input, Output
from graphkit.schedulers import SequentialScheduler

N_CELLS = 100


class Start(Cell):
    """Emit 0."""

    outputs = (Output("y", int, "zero"),)

    def process(self) -> dict[str, Any]:
        return {"y": 0}


class Noop(Cell):
    """Forward x."""

    inputs = (Input("x", int, "anything"),)
    outputs = (Output("y", int, "x"),)

    def process(self, x: int) -> dict[str, Any]:
        return {"y": x}


class Noop2(Cell):
    """Forward a, ignore b."""

    inputs = (Input("a", int, "anything"), Input("b", int, "ignored"))
    outputs = (Output("y", int, "a"),)

    def process(self, a: int, b: int) -> dict[str, Any]:
        return {"y": a}


def chain() -> tuple[Any, list[tuple[str, Cell, tuple[str, ...], tuple[str, ...]]]]:
    """The graph and its spec as (id, cell, input names, source ids) in topological order."""
    b = GraphBuilder("chain").add("n0", Start)
    spec = [("n0", Start(), (), ())]
    for i in range(1, N_CELLS):
        b.add(f"n{i}", Noop, discard=["y"] if i == N_CELLS - 1 else ())
        b.connect(f"n{i - 1}.y", f"n{i}.x")
        spec.append((f"n{i}", Noop(), ("x",), (f"n{i - 1}",)))
    return b.build(), spec


def lattice(width: int = 10, depth: int = 10) -> tuple[Any, list]:
    b = GraphBuilder("lattice")
    spec = []
    for j in range(width):
        b.add(f"l0_{j}", Start)
        spec.append((f"l0_{j}", Start(), (), ()))
    for k in range(1, depth):
        for j in range(width):
            nid = f"l{k}_{j}"
            b.add(nid, Noop2, discard=["y"] if k == depth - 1 else ())
            a, c = f"l{k - 1}_{j}", f"l{k - 1}_{(j + 1) % width}"
            b.connect(f"{a}.y", f"{nid}.a").connect(f"{c}.y", f"{nid}.b")
            spec.append((nid, Noop2(), ("a", "b"), (a, c)))
    return b.build(), spec


def floor_fn(name: str, spec: list) -> Any:
    """The floor: the tightest plain loop calling the same ``process`` methods."""
    cells = [c for _, c, _, _ in spec]
    if name == "chain":
        first, rest = cells[0], cells[1:]

        def run_chain() -> None:
            v = first.process()["y"]
            for c in rest:
                v = c.process(x=v)["y"]
        return run_chain
    index = {nid: i for i, (nid, *_) in enumerate(spec)}
    sources = [(i, c) for i, (_, c, names, _) in enumerate(spec) if not names]
    inner = [(i, c, index[s[0]], index[s[1]])
             for i, (_, c, names, s) in enumerate(spec) if names]
    values: list[Any] = [None] * len(spec)

    def run_lattice() -> None:
        for i, c in sources:
            values[i] = c.process()["y"]
        for i, c, ia, ib in inner:
            values[i] = c.process(a=values[ia], b=values[ib])["y"]
    return run_lattice


def dask_graph(spec: list) -> tuple[dict[str, Any], list[str]]:
    dsk: dict[str, Any] = {}
    for nid, cell, names, srcs in spec:
        def task(*args: Any, _cell: Cell = cell, _names: tuple = names) -> Any:
            return _cell.process(**dict(zip(_names, args)))["y"]
        dsk[nid] = (task, *srcs)
    sinks = [nid for nid, *_ in spec if not any(nid in s[3] for s in spec)]
    return dsk, sinks


def measure(fn: Any, reps: int) -> float:
    """Seconds per call of fn, over reps calls."""
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def bench(name: str, graph: Any, spec: list, rounds: int, reps: int) -> dict[str, float]:
    import dask

    dsk, sinks = dask_graph(spec)
    floor = floor_fn(name, spec)
    scheduler = SequentialScheduler(timing=True)
    cells = {nid: cell for nid, cell, _, _ in spec}

    def ours_batch() -> float:
        t0 = time.perf_counter()
        scheduler.run(graph, frames=reps, cells=cells)
        return (time.perf_counter() - t0) / reps

    floor_t, ours, dask_t = [], [], []
    dask_reps = max(1, reps // 20)
    for _ in range(rounds):
        floor_t.append(measure(floor, reps))
        ours.append(ours_batch())
        dask_t.append(measure(lambda: dask.get(dsk, sinks), dask_reps))
    f, o, d = (statistics.median(x) / N_CELLS * 1e6 for x in (floor_t, ours, dask_t))
    return {"floor_us": f, "graphkit_us": o, "dask_us": d,
            "overhead_us": o - f, "dask_overhead_us": d - f,
            "ratio_vs_dask": (d - f) / max(o - f, 1e-9)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--reps", type=int, default=2000, help="iterations per round")
    parser.add_argument("--json", action="store_true", help="print a JSON line last")
    opts = parser.parse_args(argv)
    results = {}
    for name, make in (("chain", chain), ("lattice", lattice)):
        graph, spec = make()
        results[name] = bench(name, graph, spec, opts.rounds, opts.reps)
    print(f"{'graph':<9}{'floor µs':>10}{'graphkit µs':>13}{'dask µs':>10}"
          f"{'overhead µs':>13}{'dask ovh µs':>13}{'dask/ours':>11}")
    for name, r in results.items():
        print(f"{name:<9}{r['floor_us']:>10.3f}{r['graphkit_us']:>13.3f}{r['dask_us']:>10.3f}"
              f"{r['overhead_us']:>13.3f}{r['dask_overhead_us']:>13.3f}"
              f"{r['ratio_vs_dask']:>11.1f}")
    print("(µs per cell invocation; overhead = above the plain-loop floor; timing on)")
    if opts.json:
        print(json.dumps({
            "overhead_us": max(r["overhead_us"] for r in results.values()),
            "ratio_vs_dask": min(r["ratio_vs_dask"] for r in results.values()),
            "graphs": results, "python": sys.version.split()[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
