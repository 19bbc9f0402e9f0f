"""Segmentation quality of a graph: overlap P/R/F (Hungarian) and the share of objects with
F ≥ 0.75, per scene and per category, on the mOSD scenes and on simulated table tops.

mOSD (../shared/data/mosd, labels: 1–9 table, 20.. object parts, label // 10 = object) is
scored twice: per part (every label ≥ 20 its own object) and per object. The simulated
scenes are ``--sim N`` table tops of two ranges side by side, scored against their ground
truth: narrow, the ``tabletop`` family from ``--seed`` (the params were chosen on it), and
wide, ``tabletop_wide`` from ``--wide-seed`` (other cameras, materials and dense clutter;
no choice is made on seeds from 5000), with F per clutter kind.
The graph runs through graphkit with ``kinect`` switched to the pcd / sim backend. Object
labels are read from ``--labels CELL.PORT`` (default ``restore.labels``: per input point) and scored
against per-object and simulated truth; part labels from ``--part-labels`` (default
``segment.labels``, brought to full resolution by pixel replication) against mOSD's
per-part truth. The same port may be given for both.

``--unorganized`` also runs unorganized copies of the mOSD scenes (finite points shuffled,
HEIGHT 1) through the same graph and scores them per input point.

``--json`` ends with one JSON object: ``F``, ``P``, ``R``, ``f75`` (mOSD per part), and
``mosd_object``, ``sim``, ``sim_wide`` (same keys, and ``per_kind``, ``per_surface``:
mean per-object F and f75 per clutter kind and per surface, matte, dark or shiny),
``per_scene``, ``per_category``; with
``--unorganized`` also ``unorganized`` (per part and per object) and ``unorganized_gap``
(the largest drop of a scene's per-part F).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from data_paths import real_data

from cells.evaluation.overlap import mosd_objects, overlap_score
from graphkit import RunContext, load_graph
from graphkit.progress import progress
from graphkit.schedulers import ABSENT, SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
MOSD = real_data("mosd")
CATEGORIES = [(0, 16, "boxes"), (17, 24, "stacked boxes"), (25, 32, "occluded objects"),
              (33, 44, "cylindrical objects")]


def category(name: str) -> str:
    n = int("".join(ch for ch in name if ch.isdigit()))
    return next((c for lo, hi, c in CATEGORIES if lo <= n <= hi), "other")


def run_graph(graph_file: Path, overrides: list[str], labels_port: str,
              extra_collect: tuple[str, ...] = ()) -> dict[str, list[Any]]:
    graph = load_graph(graph_file, overrides=overrides)
    with tempfile.TemporaryDirectory() as out, progress(None, graph.name) as step:
        result = SequentialScheduler().run(graph, context=RunContext(out, graph.name),
                                           collect=[labels_port, *extra_collect],
                                           on_frame=step)
    return result.collected


def summarize(scores: list[Any]) -> dict[str, float]:
    per_object = [f for s in scores for f in s.per_object_f]
    return {"F": float(np.mean([s.f for s in scores])) if scores else 0.0,
            "P": float(np.mean([s.precision for s in scores])) if scores else 0.0,
            "R": float(np.mean([s.recall for s in scores])) if scores else 0.0,
            "f75": float(np.mean([f >= 0.75 for f in per_object])) if per_object else 0.0,
            "scenes": len(scores), "objects": len(per_object)}


def _full_resolution(labels: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    sy, sx = -(-shape[0] // labels.shape[0]), -(-shape[1] // labels.shape[1])
    return np.repeat(np.repeat(labels, sy, 0), sx, 1)[:shape[0], :shape[1]]


def unorganized_copies(files: list[Path], folder: Path) -> list[Path]:
    """Each PCD of ``files`` as an unorganized copy in ``folder``: its finite points (and
    their colours and labels) shuffled (seeded by the file's place), HEIGHT 1."""
    from cells.io.pcd import read_pcd, write_pcd
    from cells.types import PointCloud
    out = []
    for n, f in enumerate(files):
        flat = read_pcd(f).flat()
        order = np.random.default_rng(n).permutation(np.flatnonzero(flat.valid_mask()))
        copy = PointCloud(flat.points[order],
                          None if flat.colors is None else flat.colors[order],
                          labels=None if flat.labels is None else flat.labels[order])
        out.append(write_pcd(folder / f.name, copy))
    return out


def eval_mosd(graph_file: Path, labels_port: str, part_port: str, folder: Path,
              sets: list[str], unorganized: bool = False) -> dict[str, Any]:
    """Scores of the graph on the mOSD scenes of ``folder``; with ``unorganized``, on
    unorganized copies of them (``unorganized_copies``), the part labels carried to the
    input points through ``organize.layout``."""
    files = sorted(folder.glob("learn*.pcd"), key=lambda p: int(p.stem[5:]))
    if not files:
        raise SystemExit(f"no learn*.pcd in {folder}")
    with tempfile.TemporaryDirectory() as tmp:
        return _eval_mosd(graph_file, labels_port, part_port,
                          unorganized_copies(files, Path(tmp)) if unorganized else files,
                          sets, unorganized)


def _eval_mosd(graph_file: Path, labels_port: str, part_port: str, files: list[Path],
               sets: list[str], unorganized: bool) -> dict[str, Any]:
    from cells.io.pcd import read_pcd
    extra = tuple({part_port, *(("organize.layout",) if unorganized else ())} -
                  {labels_port})
    collected = run_graph(graph_file, [*sets, "kinect.backend=pcd",
                                       "kinect.path=" + json.dumps([str(f) for f in files])],
                          labels_port, extra)
    layouts = collected.get("organize.layout", [None] * len(files))
    part, obj, per_scene = [], [], {}
    by_cat: dict[str, list[Any]] = defaultdict(list)
    for f, labels, parts, layout in zip(files, collected[labels_port],
                                        collected[part_port], layouts):
        truth = read_pcd(f)
        valid = truth.valid_mask()
        pred = np.where(labels >= 2, labels, 0)
        if layout is not None:  # the part labels of the organized image, per input point
            parts = layout.per_point(_full_resolution(parts, layout.shape))
        else:
            parts = _full_resolution(parts, truth.shape)
        sp = overlap_score(np.where(parts >= 2, parts, 0), mosd_objects(truth.labels, False),
                           valid)
        so = overlap_score(pred, mosd_objects(truth.labels, True), valid)
        part.append(sp)
        obj.append(so)
        by_cat[category(f.stem)].append(sp)
        per_scene[f.stem] = {"part": sp.as_dict(), "object": so.as_dict(),
                             "category": category(f.stem)}
    return {"part": summarize(part), "object": summarize(obj), "per_scene": per_scene,
            "per_category": {c: summarize(v) for c, v in by_cat.items()}}


def eval_sim(graph_file: Path, labels_port: str, n: int, seed: int, sets: list[str],
             family: str = "tabletop") -> dict[str, Any]:
    """Scores on ``n`` simulated scenes of ``family`` from ``seed``; with them, per object
    category (a ``tabletop_wide`` object's clutter kind) the mean per-object F and f75."""
    collected = run_graph(graph_file, [*sets, "kinect.backend=sim", f"kinect.scenes={n}",
                                       f"kinect.seed={seed}", f"kinect.family={family}"],
                          labels_port, ("kinect.truth",))
    scores = []
    by_kind: dict[str, list[float]] = defaultdict(list)
    by_surface: dict[str, list[float]] = defaultdict(list)
    for labels, truth in zip(collected[labels_port], collected["kinect.truth"]):
        if labels is ABSENT:
            continue
        valid = truth.labels > 0
        gt = np.where(truth.labels >= 2, truth.labels, 0)
        score = overlap_score(np.where(labels >= 2, labels, 0), gt, valid)
        scores.append(score)
        kind_of = {o.label: o.category for o in truth.objects}
        scene_objects = [o for o in truth.scene["objects"] if o["role"] == "object"]
        surface_of = {2 + i: "shiny" if o.get("shiny") else "dark"
                      if o.get("reflectance", 1.0) < 1 else "matte"
                      for i, o in enumerate(scene_objects)}
        seen = np.unique(gt[valid & (gt > 0)])  # the ids overlap_score scored, in order
        for label, f in zip(seen, score.per_object_f):
            by_kind[kind_of.get(int(label), "other")].append(f)
            by_surface[surface_of.get(int(label), "matte")].append(f)
    out = summarize(scores)
    def per(groups: dict[str, list[float]]) -> dict[str, dict[str, float]]:
        return {k: {"F": float(np.mean(v)), "f75": float(np.mean(np.asarray(v) >= 0.75)),
                    "objects": len(v)} for k, v in sorted(groups.items())}
    out.update({"family": family, "first_seed": seed, "per_kind": per(by_kind),
                "per_surface": per(by_surface)})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", type=Path, default=ROOT / "graphs" / "tabletop.yaml")
    parser.add_argument("--labels", default="restore.labels",
                        help="the output holding the object labels (cell.port)")
    parser.add_argument("--part-labels", default="segment.labels",
                        help="the output holding the part labels (cell.port)")
    parser.add_argument("--mosd", type=Path, default=MOSD)
    parser.add_argument("--sim", type=int, default=50, help="simulated scenes per range "
                        "(0: none)")
    parser.add_argument("--seed", type=int, default=1000, help="first seed of the narrow "
                        "range (the tabletop family; the params were chosen on it)")
    parser.add_argument("--wide-seed", type=int, default=5000, help="first seed of the "
                        "wide range (the tabletop_wide family; no choice is made on seeds "
                        "from 5000: tune on 4000-4999)")
    parser.add_argument("--no-wide", action="store_true", help="the narrow range only")
    parser.add_argument("--set", dest="sets", action="append", default=[],
                        metavar="CELL.PARAM=V", help="override a param of the graph "
                        "(as graphkit run --set); repeatable")
    parser.add_argument("--no-mosd", action="store_true", help="simulated scenes only")
    parser.add_argument("--unorganized", action="store_true", help="also score unorganized "
                        "copies of the mOSD scenes (points shuffled, HEIGHT 1; keys "
                        "unorganized and unorganized_gap)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--results", action="store_true", help="also write the JSON "
                        "result, stamped, to docs/results/ (the figures the docs cite)")
    opts = parser.parse_args(argv)
    mosd = (eval_mosd(opts.graph, opts.labels, opts.part_labels, opts.mosd, opts.sets)
            if not opts.no_mosd
            else {"part": None, "object": None, "per_scene": {}, "per_category": {}})
    sim = (eval_sim(opts.graph, opts.labels, opts.sim, opts.seed, opts.sets) if opts.sim
           else None)
    wide = (eval_sim(opts.graph, opts.labels, opts.sim, opts.wide_seed, opts.sets,
                     "tabletop_wide") if opts.sim and not opts.no_wide else None)
    print(f"{'scene':<10}{'category':<22}{'F part':>8}{'F obj':>8}{'f75':>7}")
    for name, s in mosd["per_scene"].items():
        print(f"{name:<10}{s['category']:<22}{s['part']['F']:>8.3f}{s['object']['F']:>8.3f}"
              f"{s['part']['f75']:>7.2f}")
    for c, s in mosd["per_category"].items():
        print(f"category {c:<23} F {s['F']:.3f}  f75 {s['f75']:.2f}  ({s['objects']} parts)")
    for name, s in (("mOSD per part", mosd["part"]), ("mOSD per object", mosd["object"]),
                    ("sim narrow", sim), ("sim wide", wide)):
        if s:
            print(f"{name:<16} F {s['F']:.3f}  P {s['P']:.3f}  R {s['R']:.3f}  "
                  f"f75 {s['f75']:.3f}  ({s['scenes']} scenes, {s['objects']} objects)")
    if wide:
        print("sim wide per clutter kind: " + ", ".join(
            f"{k} F {v['F']:.3f} f75 {v['f75']:.2f} ({v['objects']})"
            for k, v in wide["per_kind"].items()))
        print("sim wide per surface: " + ", ".join(
            f"{k} F {v['F']:.3f} f75 {v['f75']:.2f} ({v['objects']})"
            for k, v in wide["per_surface"].items()))
    out = dict(mosd["part"] or {})
    out.update({"mosd_object": mosd["object"], "sim": sim, "sim_wide": wide,
                "per_scene": mosd["per_scene"], "per_category": mosd["per_category"]})
    if opts.unorganized and not opts.no_mosd:
        flat = eval_mosd(opts.graph, opts.labels, opts.part_labels, opts.mosd, opts.sets,
                         unorganized=True)
        gaps = {name: round(s["part"]["F"] - flat["per_scene"][name]["part"]["F"], 4)
                for name, s in mosd["per_scene"].items()}
        out["unorganized"] = {"part": flat["part"], "object": flat["object"],
                              "per_scene_gap": gaps}
        out["unorganized_gap"] = max(gaps.values())
        print(f"unorganized copies: F {flat['part']['F']:.3f} per part, "
              f"{flat['object']['F']:.3f} per object; the largest per-scene F drop "
              f"{out['unorganized_gap']:.4f}")
    if opts.json:
        print(json.dumps(out))
    if opts.results:
        from results import save_results
        save_results("eval_segmentation", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
