"""Pose recall and precision of graphs/bin_picking.yaml on simulated bins, and the study's
table of every keypoint × descriptor × grouping combination.

Recall: objects at least half visible found with ADD-S < 0.1 × model diameter; precision:
share of reported detections that are such a find (see cells/evaluation/pose_score.py).
Per combination the table gives seconds per scene, correspondences per scene and the
share of them that are correct (the model keypoint, moved by the true pose of an object
of that model, lies within 1 cm of the scene keypoint). ``--json`` prints one JSON object
last with ``recall``, ``precision``, ``seconds_per_scene`` and
``median_seconds_per_scene`` of the chosen variant
(``--set`` overrides), ``stages_ms``, with ``--table`` ``table``, and with ``--wide``
``wide``: the same figures on ``bin_wide`` bins (from seed 9000; no choice was made on
them), side by side with the ``bin`` family's (seeds 5000…, the ones tuned on).

``seconds_per_scene`` is the pipeline's processing per scene: every cell's time on the
frames but the sources (the simulator, the model library), the evaluation's
``PoseScore`` and the writers. ``wall_seconds_per_scene`` is the whole run's wall time
less the simulator's, per scene: it also holds the one-off start (loading the models,
and on a fresh machine training the learned pose acceptance) and the scoring.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from graphkit import RunContext, load_graph
from graphkit.progress import progress
from graphkit.schedulers import ABSENT, SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
KEYPOINTS = ["UniformKeypoints", "ISSKeypoints", "SIFTKeypoints"]
DESCRIPTORS = ["SHOTDescriptors", "SpinImageDescriptors", "FPFHDescriptors",
               "PFHDescriptors"]
GROUPINGS = ["GeometricConsistencyGrouping", "Hough3DGrouping"]
COLLECT = ["score.metrics", "describe.features", "describe.model_features",
           "match.correspondences", "kinect.truth"]


def correct_share(features: Any, model_features: dict, corr: dict, truth: Any
                  ) -> tuple[int, int]:
    """(correspondences, correct ones) of one frame."""
    total = good = 0
    for name, c in corr.items():
        if not len(c):
            continue
        mk = model_features[name].keypoint_xyz[c.model_idx]
        sk = features.keypoint_xyz[c.scene_idx]
        ok = np.zeros(len(c), bool)
        for o in truth.objects:
            if o.model == name:
                moved = mk @ o.pose[:3, :3].T + o.pose[:3, 3]
                ok |= np.linalg.norm(moved - sk, axis=1) < 0.01
        total += len(c)
        good += int(ok.sum())
    return total, good


def evaluate(sets: list[str], scenes: int, seed: int,
             graph_file: Path = ROOT / "graphs" / "bin_picking.yaml",
             family: str = "bin") -> dict[str, Any]:
    graph = load_graph(graph_file, overrides=[f"kinect.scenes={scenes}",
                                              f"kinect.seed={seed}", f"kinect.family={family}",
                                              *sets])
    collect = [c for c in COLLECT if c.split(".")[0] in graph.nodes]
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        with progress(scenes, "bins") as step:
            result = SequentialScheduler(on_error="skip").run(
                graph, context=RunContext(out, graph.name), collect=collect, on_frame=step)
        wall = time.perf_counter() - t0
    metrics = [m for m in result.collected["score.metrics"] if m is not ABSENT]
    found = sum(m["found"] for m in metrics)
    objects = sum(m["objects"] for m in metrics)
    correct = sum(m["correct"] for m in metrics)
    detections = sum(m["detections"] for m in metrics)
    n_corr = n_good = 0
    if collect == COLLECT:  # a descriptor pipeline (PPF has no correspondences)
        for f, mf, c, t in zip(*(result.collected[k] for k in COLLECT[1:])):
            if f is ABSENT:
                continue
            a, b = correct_share(f, mf, c, t)
            n_corr, n_good = n_corr + a, n_good + b
    cells = result.stats.cells
    source_ms = cells["kinect"].total_ns * 1e-6
    pipeline = [nid for nid, n in graph.nodes.items() if n.cls.inputs and n.cls.outputs
                and n.cls.__name__ != "PoseScore" and nid in cells]
    pipeline_ms = sum(cells[nid].total_ns for nid in pipeline) * 1e-6
    stages = {s: cells[s].total_ns * 1e-6 / max(len(metrics), 1) for s in cells
              if s in pipeline}
    per_frame = [sum(f) * 1e-9 for f in zip(*(cells[nid].samples for nid in pipeline))]
    return {"sets": sets, "scenes": len(metrics), "recall": found / objects if objects else 0.0,
            "precision": correct / detections if detections else 0.0,
            "objects": objects, "detections": detections,
            "seconds_per_scene": pipeline_ms / 1e3 / max(len(metrics), 1),
            "median_seconds_per_scene": float(np.median(per_frame)) if per_frame else 0.0,
            "wall_seconds_per_scene": (wall * 1e3 - source_ms) / 1e3 / max(len(metrics), 1),
            "stages_ms": stages, "correspondences_per_scene": n_corr / max(len(metrics), 1),
            "correct_share": n_good / n_corr if n_corr else 0.0,
            "failures": [str(f) for f in result.failures]}


PARTS = ROOT / "tests" / "data" / "parts"
PART_DBS = ROOT / "runs" / "parts"  # ignored: built and trained here, reused while fresh


def part_database(name: str, quiet: bool = False) -> tuple[Path, dict[str, Any]]:
    """The model database of the part set ``name`` (``tests/data/parts/NAME``: STL files
    and ``parts.json``, their units and symmetries), its pose acceptance trained on
    simulated bins of those parts (``graphkit models train``; seeds disjoint from the
    evaluated ones), and that acceptance's card. Built once per set, code and settings,
    then reused."""
    import hashlib
    import shutil
    from dataclasses import asdict

    from cells.binpicking import training
    from cells.models.db import ModelDB
    from cells.models.model import load_model_file
    folder = PARTS / name
    sets = sorted(p.name for p in PARTS.iterdir() if (p / "parts.json").is_file())
    if not (folder / "parts.json").is_file():
        raise SystemExit(f"error: no part set '{name}' in {PARTS} (sets: "
                         f"{', '.join(sets)})")
    manifest = json.loads((folder / "parts.json").read_text())
    files = sorted(folder.glob("*.stl"))
    settings = training.AcceptanceSettings()
    digest = hashlib.sha256(training.data_key(settings).encode())
    for f in [folder / "parts.json", *files]:
        digest.update(f.name.encode() + f.read_bytes())
    db = PART_DBS / f"{name}-{digest.hexdigest()[:12]}.sqlite"
    if not db.exists():
        PART_DBS.mkdir(parents=True, exist_ok=True)
        building = db.with_suffix(".building")
        building.unlink(missing_ok=True)
        store = ModelDB(building)
        for f in files:
            store.add(load_model_file(f.stem, f, manifest["units"],
                                      symmetric=f.stem in manifest.get("symmetric", ())))
        store.close()
        with progress(settings.scenes + settings.held_out, f"training on {name}",
                      quiet) as step:
            training.train_database(str(building), settings, step)
        shutil.move(building, db)
    store = ModelDB(db, create=False)
    card = store.trained(training.NAME)[0]
    store.close()
    return db, {k: card[k] for k in ("trained_on", "scores", "data_key", "models_key")
                if k in card} | {"settings": card.get("settings", asdict(settings))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--graph", type=Path, default=ROOT / "graphs" / "bin_picking.yaml",
                        help="the graph evaluated (e.g. graphs/bin_picking_ppf.yaml)")
    parser.add_argument("--set", dest="sets", action="append", default=[],
                        help="override of the evaluated variant (as graphkit run --set)")
    parser.add_argument("--parts", metavar="NAME", help="bins of the part set NAME "
                        "(tests/data/parts/NAME, e.g. machined) instead of the "
                        "simulator's parts: its database is built and its acceptance "
                        "trained first (on bin seeds disjoint from the scored ones)")
    parser.add_argument("--wide", action="store_true", help="also score the wide range "
                        "side by side: bin_wide bins (other camera heights, tilts and "
                        "turns, dark and glossy parts, dark bins, 0.8-1.3x noise) from "
                        "--wide-seed, which no choice was made on (key wide)")
    parser.add_argument("--wide-seed", type=int, default=9000)
    parser.add_argument("--table", action="store_true",
                        help="also every keypoint × descriptor × grouping combination")
    parser.add_argument("--table-scenes", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--results", action="store_true", help="also write the JSON "
                        "result, stamped, to docs/results/ (the figures the docs cite)")
    opts = parser.parse_args(argv)
    sets, card = list(opts.sets), None
    if opts.parts:
        db, card = part_database(opts.parts)
        sets += [f"kinect.bin_models={db}", f"library.db={db}"]
        print(f"part set '{opts.parts}': {db}, pose acceptance trained on "
              f"{card['trained_on']} (held-out AUC {card['scores']['auc_both_stages']})")
    best = evaluate(sets, opts.scenes, opts.seed, opts.graph)
    best["sets"] = opts.sets
    if card is not None:
        best["parts"] = {"name": opts.parts, "acceptance": card}
    print(f"{best['scenes']} simulated bins ({' '.join(opts.sets) or 'defaults'}): recall "
          f"{best['recall']:.3f}, precision {best['precision']:.3f} "
          f"({best['detections']} detections, {best['objects']} objects), "
          f"{best['seconds_per_scene']:.2f} s per scene (processing; median "
          f"{best['median_seconds_per_scene']:.2f} s; "
          f"{best['wall_seconds_per_scene']:.2f} s wall, start-up and scoring included)")
    print("  ms per scene by stage: " + ", ".join(f"{k} {v:.0f}"
                                                  for k, v in best["stages_ms"].items()))
    out = dict(best)
    if opts.wide:
        wide = evaluate(sets, opts.scenes, opts.wide_seed, opts.graph, "bin_wide")
        print(f"{wide['scenes']} bin_wide bins from seed {opts.wide_seed}: recall "
              f"{wide['recall']:.3f}, precision {wide['precision']:.3f} "
              f"({wide['detections']} detections, {wide['objects']} objects), "
              f"{wide['seconds_per_scene']:.2f} s per scene")
        out["wide"] = {k: wide[k] for k in ("scenes", "recall", "precision", "objects",
                                            "detections", "seconds_per_scene",
                                            "median_seconds_per_scene", "failures")}
    if opts.table:
        rows = []
        print("\n| keypoints | descriptor | grouping | s/scene | corr/scene | correct | "
              "recall | precision |\n|---|---|---|---|---|---|---|---|")
        for kp, de, gr in itertools.product(KEYPOINTS, DESCRIPTORS, GROUPINGS):
            r = evaluate([f"keypoints.cell={kp}", f"describe.cell={de}",
                          f"group.cell={gr}"], opts.table_scenes, opts.seed + 1000)
            rows.append({"keypoints": kp, "descriptor": de, "grouping": gr,
                         **{k: r[k] for k in ("seconds_per_scene",
                                              "correspondences_per_scene", "correct_share",
                                              "recall", "precision", "failures")}})
            print(f"| {kp} | {de} | {gr} | {r['seconds_per_scene']:.2f} | "
                  f"{r['correspondences_per_scene']:.0f} | {r['correct_share']:.3f} | "
                  f"{r['recall']:.3f} | {r['precision']:.3f} |", flush=True)
        out["table"] = rows
    if opts.json:
        print(json.dumps(out))
    if opts.results:
        from results import save_results
        save_results(f"eval_poses-{opts.graph.stem}" +
                     (f"-{opts.parts}" if opts.parts else ""), out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
