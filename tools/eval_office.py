"""Table and chair recognition of graphs/office_objects.yaml on simulated office scenes.

Two ranges side by side: ``narrow``, the ``office`` family from seed 7000 (a TurtleBot-height
camera; the patterns and params were chosen on it, on ``office`` from 7100 and on
``office_wide`` from 6000, 7000, 7500, 8000 and 8500), and ``wide``, the ``office_wide``
family from seed 9000 (other camera heights, pitches and rolls, dark and shiny surfaces,
clutter; no choice was made on it). Both hold every furniture kind of :mod:`cells.sim.office`.

Protocol (the original study's 27 scenes, now with ground truth), per range: scenes are
taken in seed order; the first 12 in which a table shows at
least ``--min-pixels`` pixels are "table" scenes, the first 15 in which no table shows at
all are "no table" scenes (scenes in between are ambiguous and skipped). A scene is
classified "table" when a table is reported. Chairs: the first 30 scenes showing a chair
at least half in the image (mesh vertices), 30 % of that unoccluded and of at least
``--min-pixels`` pixels; such chairs must be found (recall) when the sensor returned depth
for at least ``--min-pixels`` of their pixels (black fabric at 3 m gives the Kinect next
to nothing: ``chairs_unseen`` counts those, and ``chair_recall_in_view`` is the recall
with them required too);
a reported chair is correct when its box centre lies within ``--reach`` of a true chair's
footprint (any chair: barely seen ones are neither required nor counted against).
Per kind: a table scene's kind is its largest table's (``table_legs``, ``table_pedestal``,
``table_round``, ``desk``); chairs (``chair``, ``swivel_chair``, ``armchair``) are found or
not by their own kind. ``--json`` ends with one JSON object: per range (``narrow``,
``wide``) ``tables_correct``, ``scenes``, ``chair_precision``, ``chair_recall``,
``swivel_share`` (of the required chairs), ``ms_per_frame``, the confusion table and
``by_kind`` (tables, chairs, and chairs by surface: matte, dark or shiny).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from cells.sim.families import make_scene
from cells.sim.render import SceneRenderer
from graphkit import RunContext, load_graph
from graphkit.build import Override
from graphkit.progress import progress
from graphkit.schedulers import ABSENT, SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
STAGES = ["half", "smooth", "planes", "structure", "parts", "recognize"]




RANGES = {"narrow": ("office", 7000), "wide": ("office_wide", 9000)}


def select(family: str, seed: int, min_pixels: int, tables: int, empty: int, chairs: int
           ) -> tuple[dict[str, list[int]], dict[int, str]]:
    """Seeds of the table, no-table and chair scenes of the protocol, and the kind
    (model) of each table scene's largest table, by seed."""
    out: dict[str, list[int]] = {"table": [], "empty": [], "chair": []}
    kinds: dict[int, str] = {}
    s = seed
    while (len(out["table"]) < tables or len(out["empty"]) < empty
           or len(out["chair"]) < chairs):
        scene = make_scene(family, s)
        truths = SceneRenderer(scene).objects()  # noise-free: pixels, visible fraction
        table_px = [o.pixels for o in truths if o.category == "table"]
        if max(table_px, default=0) >= min_pixels and len(out["table"]) < tables:
            out["table"].append(s)
            kinds[s] = max((o for o in truths if o.category == "table"),
                           key=lambda o: o.pixels).model
        elif max(table_px, default=0) == 0 and len(out["empty"]) < empty:
            out["empty"].append(s)
        camera = scene.camera.model_dump()
        if (any(required_chair(o, camera, min_pixels) for o in truths)
                and len(out["chair"]) < chairs):
            out["chair"].append(s)
        s += 1
    return out, kinds


def in_view(obj: Any, camera: dict[str, Any]) -> float:
    """Share of an object's mesh vertices (ObjectTruth) that project inside the image."""
    if obj.mesh is None:
        return 1.0
    v = obj.mesh.vertices @ obj.pose[:3, :3].T + obj.pose[:3, 3]
    w, h, f = camera["width"], camera["height"], camera["focal"]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = f * v[:, 0] / v[:, 2] + (w - 1) / 2
        r = f * v[:, 1] / v[:, 2] + (h - 1) / 2
    return float(np.mean((v[:, 2] > 0) & (u >= 0) & (u < w) & (r >= 0) & (r < h)))


def required_chair(obj: Any, camera: dict[str, Any], min_pixels: int) -> bool:
    """A chair that must be found: at least half of it in the image, 30 % of that
    unoccluded, and ``min_pixels`` pixels."""
    return (obj.category == "chair" and obj.pixels >= min_pixels
            and obj.visible_fraction >= 0.3 and in_view(obj, camera) >= 0.5)


def footprint_distance(point_xy: np.ndarray, obj: dict[str, Any]) -> float:
    """Distance (m) from a world point to an object's footprint rectangle (its parts)."""
    pose = np.asarray(obj["pose"])
    local = np.linalg.inv(pose) @ np.array([*point_xy, pose[2, 3], 1.0])
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for part in obj["parts"]:
        off = np.asarray(part["offset"])[:2, 3]
        size = part["size"]
        half = np.array(size[:2]) / 2 if part["kind"] == "box" else np.full(2, size[0])
        lo, hi = np.minimum(lo, off - half), np.maximum(hi, off + half)
    return float(np.linalg.norm(np.maximum(0, np.maximum(lo - local[:2], local[:2] - hi))))


def run(family: str, seeds: list[int], sets: list[str]
        ) -> tuple[list[list[Any]], list[Any], dict]:
    """Run the graph on the scenes; (objects per scene, truths, per-cell ms per frame)."""
    with tempfile.TemporaryDirectory() as tmp:
        files = [make_scene(family, s).save(Path(tmp) / f"scene_{s}.json") for s in seeds]
        overrides = [Override("kinect", ("scene_file",), [str(f) for f in files],
                              "kinect.scene_file=…"), *sets]
        graph = load_graph(ROOT / "graphs" / "office_objects.yaml", overrides=overrides)
        with progress(None, "office scenes") as step:
            result = SequentialScheduler(on_error="stop").run(
                graph, context=RunContext(tmp, graph.name),
                collect=["recognize.objects", "kinect.truth"], on_frame=step)
    cells = result.stats.cells
    ms = {s: cells[s].total_ns * 1e-6 / max(len(seeds), 1) for s in STAGES}
    objects = [o if o is not ABSENT else [] for o in result.collected["recognize.objects"]]
    return objects, result.collected["kinect.truth"], ms


def chair_counts(objects: list[Any], truth: Any, min_pixels: int, reach: float,
                 kinds: dict[str, dict[str, int]] | None = None
                 ) -> tuple[int, int, int, int, int, int]:
    """(required chairs, found, reported chairs counted, correct, unseen chairs, found
    of them) of one scene. A chair in view (``required_chair``) is required when the
    sensor returned depth for ``min_pixels`` of its pixels, else it is unseen. Per chair
    kind, ``kinds`` counts the required and found ones."""
    scene_objs = [o for o in truth.scene["objects"] if o["role"] == "object"]
    chairs = [(so, ot) for so, ot in zip(scene_objs, truth.objects)
              if ot.category == "chair"]
    camera = truth.scene["camera"]
    in_frame = {i for i, (_, ot) in enumerate(chairs)
                if required_chair(ot, camera, min_pixels)}
    required = {i for i in in_frame
                if np.count_nonzero(truth.labels == chairs[i][1].label) >= min_pixels}
    unseen = in_frame - required
    taken: set[int] = set()
    reported = correct = 0
    for det in sorted((o for o in objects if o.cls == "chair"), key=lambda o: -o.score):
        d = [footprint_distance(det.center[:2], so) for so, _ in chairs]
        order = [i for i in np.argsort(d) if d[i] <= reach and i not in taken]
        if order:
            taken.add(order[0])
            if order[0] in required or chairs[order[0]][1].pixels > 0:
                reported += 1
                correct += 1
        else:
            reported += 1
    for i in required if kinds is not None else ():
        so = chairs[i][0]
        surface = ("shiny" if so.get("shiny") else "dark" if so.get("reflectance", 1.0) < 1
                   else "matte")
        for key in (chairs[i][1].model, f"surface:{surface}"):
            tally = kinds.setdefault(key, {"required": 0, "found": 0})
            tally["required"] += 1
            tally["found"] += i in taken
    return (len(required), len(required & taken), reported, correct, len(unseen),
            len(unseen & taken))


def evaluate(family: str, seed: int, opts: argparse.Namespace) -> dict[str, Any]:
    """The protocol on one family from ``seed``: the figures of one range."""
    chosen, kinds = select(family, seed, opts.min_pixels, opts.tables, opts.empty,
                           opts.chairs)
    table_seeds = chosen["table"] + chosen["empty"]
    objects, _, ms = run(family, table_seeds, opts.sets)
    confusion = {"table": {"table": 0, "no table": 0}, "no table": {"table": 0,
                                                                     "no table": 0}}
    wrong = []
    tables_by_kind: dict[str, dict[str, int]] = {}
    for seed_, objs in zip(table_seeds, objects):
        true = "table" if seed_ in chosen["table"] else "no table"
        said = "table" if any(o.cls == "table" for o in objs) else "no table"
        confusion[true][said] += 1
        if true != said:
            wrong.append(seed_)
        if true == "table":
            tally = tables_by_kind.setdefault(kinds[seed_], {"scenes": 0, "found": 0})
            tally["scenes"] += 1
            tally["found"] += said == "table"
    tables_correct = confusion["table"]["table"] + confusion["no table"]["no table"]
    c_objects, c_truth, c_ms = run(family, chosen["chair"], opts.sets)
    req = found = rep = good = unseen = unseen_found = 0
    chairs_by_kind: dict[str, dict[str, int]] = {}
    missed, false = [], []
    for seed_, objs, truth in zip(chosen["chair"], c_objects, c_truth):
        a, b, c, d, e, f = chair_counts(objs, truth, opts.min_pixels, opts.reach,
                                        chairs_by_kind)
        req, found, rep, good = req + a, found + b, rep + c, good + d
        unseen, unseen_found = unseen + e, unseen_found + f
        missed += [seed_] * (a - b)
        false += [seed_] * (c - d)
    for tally in chairs_by_kind.values():
        tally["recall"] = tally["found"] / tally["required"]
    chairs_by_surface = {k.removeprefix("surface:"): chairs_by_kind.pop(k)
                         for k in sorted(chairs_by_kind) if k.startswith("surface:")}
    frame_ms = statistics.mean([sum(ms.values()), sum(c_ms.values())])
    return {"family": family, "first_seed": seed, "tables_correct": tables_correct,
            "scenes": len(table_seeds), "confusion": confusion, "misclassified_seeds": wrong,
            "chair_precision": good / rep if rep else 0.0,
            "chair_recall": found / req if req else 0.0, "chairs_required": req,
            "chairs_reported": rep, "chair_scenes": len(chosen["chair"]),
            "chairs_unseen": unseen, "chair_recall_in_view": (found + unseen_found)
            / (req + unseen) if req + unseen else 0.0,
            "missed_chair_seeds": missed, "false_chair_seeds": false,
            "swivel_share": chairs_by_kind.get("swivel_chair", {}).get("required", 0)
            / req if req else 0.0,
            "by_kind": {"tables": dict(sorted(tables_by_kind.items())),
                        "chairs": dict(sorted(chairs_by_kind.items())),
                        "chair_surfaces": chairs_by_surface},
            "ms_per_frame": frame_ms, "stages_ms": {k: (ms[k] + c_ms[k]) / 2 for k in ms},
            "seeds": chosen}


def report(name: str, out: dict[str, Any]) -> None:
    c = out["confusion"]
    print(f"{name} ({out['family']} from seed {out['first_seed']}):")
    print(f"  tables: {out['tables_correct']}/{out['scenes']} scenes classified correctly "
          f"(true table → said table {c['table']['table']}, no table "
          f"{c['table']['no table']}; true no table → said table "
          f"{c['no table']['table']}, no table {c['no table']['no table']})")
    print("  tables by kind: " + ", ".join(f"{k} {v['found']}/{v['scenes']}" for k, v in
                                          out["by_kind"]["tables"].items()))
    print(f"  chairs on {out['chair_scenes']} scenes: precision "
          f"{out['chair_precision']:.3f} ({round(out['chair_precision'] * out['chairs_reported'])}"
          f"/{out['chairs_reported']}), recall {out['chair_recall']:.3f} "
          f"(of {out['chairs_required']}; {out['swivel_share']:.0%} swivel chairs)")
    print(f"  {out['chairs_unseen']} more chairs in view the sensor barely saw (under "
          f"--min-pixels of depth); with them required, recall "
          f"{out['chair_recall_in_view']:.3f}")
    print(f"  missed chairs in seeds {out['missed_chair_seeds']}, false ones in "
          f"{out['false_chair_seeds']}")
    print("  chairs by kind: " + ", ".join(f"{k} {v['found']}/{v['required']}" for k, v in
                                          out["by_kind"]["chairs"].items()))
    print("  chairs by surface: " + ", ".join(f"{k} {v['found']}/{v['required']}" for k, v
                                             in out["by_kind"]["chair_surfaces"].items()))
    print(f"  {out['ms_per_frame']:.1f} ms per frame (source excluded): " + ", ".join(
        f"{k} {v:.1f}" for k, v in out["stages_ms"].items()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--range", dest="ranges", choices=sorted(RANGES), action="append",
                        help="narrow or wide (default: both)")
    parser.add_argument("--seed", type=int, help="first seed (default: 7000 narrow, "
                        "9000 wide)")
    parser.add_argument("--tables", type=int, default=12)
    parser.add_argument("--empty", type=int, default=15)
    parser.add_argument("--chairs", type=int, default=30)
    parser.add_argument("--min-pixels", type=int, default=1500)
    parser.add_argument("--reach", type=float, default=0.35)
    parser.add_argument("--set", dest="sets", action="append", default=[])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--results", action="store_true", help="also write the JSON "
                        "result, stamped, to docs/results/ (the figures the docs cite)")
    opts = parser.parse_args(argv)
    out: dict[str, Any] = {}
    for name in opts.ranges or list(RANGES):
        family, first = RANGES[name]
        out[name] = evaluate(family, first if opts.seed is None else opts.seed, opts)
        report(name, out[name])
    if opts.json:
        print(json.dumps(out))
    if opts.results:
        from results import save_results
        save_results("eval_office", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
