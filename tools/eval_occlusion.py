"""Boundary classification of the occlusion pipeline against ground truth.

Simulated occlusion scenes (``--scenes``, default 30, from ``--seed``; ``--family
occlusion_wide`` for the shapes and views no choice was made on): every object boundary
pixel (an
object pixel with a 4-neighbour outside the object, in the measured labels) gets a true
class from the noise-free render at that neighbour: the object itself there (its data is
missing) → missing; a nearer object → occluded; anything else → true contour. Pixels on
the image border are left out. Per class: precision, recall, F (``boundary_f``).

mOSD learn scenes with occluded objects (``--mosd``, default learn25 and learn29 in
../shared/data/mosd): a boundary pixel whose neighbour belongs to another, nearer object
(measured depth) is occluded; precision and recall of the ``occluded`` class. These
clouds are registered to the colour camera, and the classifier is told so.

The classifier sees only depth and the object masks (the true labels here, so segmentation
errors do not mix in): the learned one by default (``cells/occlusion/learned.py``, trained
on other seeds, with its checks of the measured evidence), ``--classifier rules`` the rules
alone. The whole graph ``graphs/occlusion_repair.yaml`` is timed on ``--graph-frames``
simulated frames (every cell, the simulator and the writers included). ``--json``
ends with one JSON object: ``classifier``, ``boundary_f`` per class,
``boundary`` (P/R/F per class), ``mosd_occluded`` (P/R), ``ms_per_frame`` (the
classification), ``graph_ms_per_frame`` (median and max) and
``chamfer_before``, ``chamfer_after`` (mean over objects at least 20 % hidden, metres),
``false_fill_area`` (m² of added surface farther than 1 cm from the true one) and
``behind_contours_area`` (m² of added surface that projects, in the image, beyond the
object's own pixels and the regions behind its truly occluded or missing boundaries: fill
behind true contours); ``chamfer_after_mesh``, ``fscore_before``, ``fscore_after_mesh``
(the objects' meshes as the graph writes them, or their points where no valid mesh
comes), ``worse_share`` (objects whose mesh is farther from the truth than their visible
points) and ``by_kind`` (per object category), ``target_segmentation_f`` (the overlap F of
each scene's target under the table-top segmentation: repair failures told from
segmentation failures) and ``family``. ``--unrestricted`` completes behind every boundary, to compare.

Completion (``cells/occlusion/completion.py``) on the same scenes: each object's measured
points (true mask), before and after adding its shape-prior completion, against samples
of its true complete mesh: Chamfer distance and F-score at 5 mm.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from data_paths import real_data

from cells.geometry.image import shift
from cells.occlusion.codes import CLASS_NAMES, DIRECTIONS, OCCLUDED
from cells.occlusion.rules import classify_boundaries
from cells.occlusion.truth import border_mask, true_classes

ROOT = Path(__file__).resolve().parents[1]
DATA = real_data("mosd")


def scores(pred: np.ndarray, truth: np.ndarray) -> dict[str, dict[str, float]]:
    out = {}
    for k, name in CLASS_NAMES.items():
        tp = int(((pred == k) & (truth == k)).sum())
        p_n, t_n = int((pred == k).sum()), int((truth == k).sum())
        p = tp / p_n if p_n else 0.0
        r = tp / t_n if t_n else 0.0
        out[name] = {"P": p, "R": r, "F": 2 * p * r / (p + r) if p + r else 0.0,
                     "predicted": p_n, "true": t_n}
    return out


def classifier(method: str = "learned") -> Any:
    """The boundary classifier ``ClassifyBoundaries`` runs with ``method``: a function
    (points, objects, registered=False) → Boundaries."""
    if method == "rules":
        return classify_boundaries
    from cells.occlusion.learned import classify_learned, load_model
    model = load_model()
    return lambda points, objects, registered=False: classify_learned(
        points, objects, model, registered)


def evaluate_sim(scenes: int, seed: int, method: str = "learned",
                 family: str = "occlusion") -> tuple[dict[str, Any], float]:
    from cells.sim.families import make_scene
    from cells.sim.kinect_model import KinectNoise
    from cells.sim.render import SceneRenderer
    classify = classifier(method)
    preds, truths, ms = [], [], []
    for k in range(scenes):
        renderer = SceneRenderer(make_scene(family, seed + k))
        frame, gt = renderer.render(KinectNoise(), np.random.default_rng([seed + k, 0]))
        ideal = renderer.ideal()
        points = frame.to_cloud().points
        t0 = time.perf_counter()
        pred = classify(points, gt.labels).classes
        ms.append((time.perf_counter() - t0) * 1e3)
        truth = true_classes(gt.labels, ideal["labels"], ideal["depth"])
        keep = ~border_mask(truth.shape) & (truth > 0)
        preds.append(pred[keep])
        truths.append(truth[keep])
    return scores(np.concatenate(preds), np.concatenate(truths)), float(np.median(ms))


def chamfer(pred: np.ndarray, true: np.ndarray, at: float = 0.005) -> tuple[float, float]:
    """(Chamfer distance m: mean of both directions' mean nearest distances, F-score at
    ``at``) between point sets (N, 3) and (M, 3)."""
    from scipy.spatial import cKDTree
    d_pt, _ = cKDTree(true).query(pred)
    d_tp, _ = cKDTree(pred).query(true)
    p, r = float((d_pt < at).mean()), float((d_tp < at).mean())
    return 0.5 * (float(d_pt.mean()) + float(d_tp.mean())), (2 * p * r / (p + r)
                                                             if p + r else 0.0)


def evaluate_completion(scenes: int, seed: int, hidden: float = 0.2,
                        restrict: bool = True, repair: str = "prior",
                        method: str = "learned", mesh: dict[str, Any] | None = None,
                        family: str = "occlusion") -> dict[str, Any]:
    """Chamfer and F-score (5 mm) of each object's points before and after completion
    against its true complete surface, on simulated occlusion scenes. ``restrict``: as
    the graph, complete only behind the boundaries classified occluded or missing.
    ``repair``: ``prior`` (CompleteObjects), or the study's baselines ``convex_hull``
    (ConvexHullCompletion) and ``none`` (NoCompletion: the measured points alone).
    ``mesh``: MeshObjects params other than the graph's, for the meshes scored."""
    from scipy.spatial import cKDTree

    from cells.features.normals import OrganizedNormals
    from cells.occlusion.baselines import convex_hull_completion
    from cells.occlusion.completion import (
        Completion,
        complete_object,
        hidden_region,
        observe_samples,
    )
    from cells.occlusion.meshing import MeshObjects, mesh_points
    from cells.segmentation.cells import SupportPlane
    from cells.sim.families import make_scene
    from cells.sim.kinect_model import KinectNoise
    from cells.sim.render import SceneRenderer
    from cells.types import Intrinsics
    mesh_params = MeshObjects.Params(**(mesh or {}))  # the graph's meshing, or as asked
    classify = classifier(method)
    rows, false_area, behind_area, ms = [], 0.0, 0.0, []
    for k in range(scenes):
        renderer = SceneRenderer(make_scene(family, seed + k))
        frame, gt = renderer.render(KinectNoise(), np.random.default_rng([seed + k, 0]))
        cloud = frame.to_cloud()
        plane = SupportPlane().process(OrganizedNormals().process(cloud)["cloud"],
                                       frame)["plane"]
        if plane is None:
            continue
        classes = (classify(cloud.points, gt.labels).classes
                   if restrict and repair == "prior" else None)  # only the prior uses them
        ideal = renderer.ideal()
        truth = true_classes(gt.labels, ideal["labels"], ideal["depth"])
        camera = Intrinsics.from_cloud(cloud.points)
        for obj in gt.objects:
            mask = (gt.labels == obj.label) & cloud.valid_mask()
            pts = cloud.points[mask].astype(np.float64)
            if len(pts) < 50 or obj.mesh is None:
                continue
            true = _surface_samples(obj.mesh, obj.pose)
            t0 = time.perf_counter()
            allowed = None if classes is None else hidden_region(
                gt.labels, classes, obj.label, cloud.valid_mask())
            if repair == "convex_hull":
                done = convex_hull_completion(pts, obj.label)
            elif repair == "none":
                done = Completion(obj.label, np.empty((0, 3)), "none", {}, 0.005)
            else:
                done = complete_object(pts, obj.label, cloud.points, plane.normal.astype(
                    np.float64), float(plane.offset), allowed=allowed, camera=camera)
            ms.append((time.perf_counter() - t0) * 1e3)
            before = chamfer(pts, true)
            completed = np.concatenate([pts, done.added])
            after = chamfer(completed, true)
            # the product: the object's mesh as the graph writes it (its points when no
            # valid mesh comes of them)
            made, _ = mesh_points(completed, mesh_params)
            after_mesh = chamfer(_mesh_samples(made[0]) if made else completed, true)
            wrong = 0.0
            if len(done.added):
                d, _ = cKDTree(true).query(done.added)
                wrong = float((d > 0.01).sum() * done.spacing ** 2)
            false_area += wrong
            # fill behind a true contour: added surface seen (in the image) where the
            # truth allows none — beyond the object's own pixels and the regions behind
            # its truly occluded or missing boundaries
            behind = 0.0
            if len(done.added):
                may = hidden_region(gt.labels, truth, obj.label, cloud.valid_mask(),
                                    min_run=1)  # the truth: every pixel counts
                _, _, pixel, inside = observe_samples(done.added, cloud.points, 0.01,
                                                      camera)
                behind = float((inside & ~may.reshape(-1)[pixel]).sum() * done.spacing ** 2)
            behind_area += behind
            rows.append({"scene": seed + k, "label": obj.label, "category": obj.category,
                         "visible_fraction": obj.visible_fraction,
                         "primitive": done.primitive, "chamfer_before": before[0],
                         "chamfer_after": after[0], "f5_before": before[1],
                         "f5_after": after[1], "chamfer_after_mesh": after_mesh[0],
                         "f5_after_mesh": after_mesh[1], "meshed": made is not None,
                         "added_area": done.added_area,
                         "false_fill_area": wrong, "behind_contours_area": behind})
    hid = [r for r in rows if r["visible_fraction"] <= 1 - hidden]
    cb = float(np.mean([r["chamfer_before"] for r in hid])) if hid else float("nan")
    ca = float(np.mean([r["chamfer_after"] for r in hid])) if hid else float("nan")
    def mean(key: str, of: list[dict] = hid) -> float | None:
        return float(np.mean([r[key] for r in of])) if of else None

    by_kind = {}
    for kind in sorted({r["category"] for r in hid}):
        of = [r for r in hid if r["category"] == kind]
        by_kind[kind] = {"objects": len(of), **{k: mean(k, of) for k in (
            "chamfer_before", "chamfer_after", "chamfer_after_mesh", "f5_before",
            "f5_after_mesh")}}
    return {"objects": len(rows), "hidden_objects": len(hid), "chamfer_before": cb,
            "chamfer_after": ca, "reduction": 1 - ca / cb if hid else float("nan"),
            "chamfer_after_mesh": mean("chamfer_after_mesh"),
            "fscore_before": mean("f5_before"), "fscore_after_mesh": mean("f5_after_mesh"),
            "worse_share": float(np.mean([r["chamfer_after_mesh"] > r["chamfer_before"]
                                          for r in hid])) if hid else None,
            "meshed_share": float(np.mean([r["meshed"] for r in hid])) if hid else None,
            "by_kind": by_kind,
            "f5_before": float(np.mean([r["f5_before"] for r in hid])) if hid else None,
            "f5_after": float(np.mean([r["f5_after"] for r in hid])) if hid else None,
            "false_fill_area": false_area, "behind_contours_area": behind_area,
            "ms_per_object": float(np.median(ms))
            if ms else None, "rows": rows}


def _mesh_samples(mesh: Any, n: int = 20000) -> np.ndarray:
    """(n, 3) uniform samples of a mesh's surface (its own frame)."""
    from cells.o3d import open3d as o3d
    o3d.utility.random.seed(0)
    return np.asarray(mesh.to_open3d().sample_points_uniformly(n).points)


def _surface_samples(mesh: Any, pose: np.ndarray, n: int = 20000) -> np.ndarray:
    """(n, 3) uniform samples of a mesh (object frame) placed by ``pose``, camera frame."""
    from cells.o3d import open3d as o3d
    m = mesh.transformed(pose).to_open3d()
    o3d.utility.random.seed(0)
    return np.asarray(m.sample_points_uniformly(n).points)


def hole_fill_timing(sizes: tuple[int, ...] = (24, 48, 100), repeats: int = 5
                     ) -> dict[int, float]:
    """Median ms to close and fair one hole of each size (boundary edges), cut out of a
    sphere mesh; MeshLab's one-off start-up is paid before timing."""
    from cells.o3d import open3d as o3d
    from cells.occlusion.meshing import boundary_loops, fill_holes
    from cells.types import Mesh
    out = {}
    for n in sizes:
        m = o3d.geometry.TriangleMesh.create_sphere(0.05, resolution=n // 2)
        v, f = np.asarray(m.vertices), np.asarray(m.triangles)
        ring = np.sort(np.unique(np.round(v[:, 2], 9)))[-2]  # the first ring below the pole
        cap = v[f][:, :, 2].min(axis=1) >= ring - 1e-9  # the cap's fan: that ring opens
        mesh = Mesh(v, f[~cap])
        edges = [len(loop) for loop in boundary_loops(mesh.triangles)]
        assert edges == [n], (n, edges)
        fill_holes(mesh, n)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            closed = fill_holes(mesh, n)
            times.append((time.perf_counter() - t0) * 1e3)
        assert not boundary_loops(closed.triangles)
        out[n] = float(np.median(times))
    return out


def target_segmentation(scenes: int, seed: int, family: str) -> dict[str, Any]:
    """The table-top segmentation (graphs/tabletop.yaml, as occlusion_repair.yaml runs
    it) of each scene's target: the overlap F of its true pixels with the predicted
    object that overlaps them best; the mean and per target kind."""
    from cells.sim.families import make_scene
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import SequentialScheduler
    graph = load_graph(ROOT / "graphs" / "tabletop.yaml", overrides=[
        f"kinect.family={family}", f"kinect.scenes={scenes}", f"kinect.seed={seed}"])
    with tempfile.TemporaryDirectory() as out:
        got = SequentialScheduler().run(graph, context=RunContext(out),
                                        collect=["restore.labels", "kinect.truth"]).collected
    rows = []
    for k, (labels, truth) in enumerate(zip(got["restore.labels"], got["kinect.truth"])):
        target = make_scene(family, seed + k).labels()["target"]
        mine = truth.labels == target
        kind = next(o.category for o in truth.objects if o.label == target)
        best = 0.0
        for label in np.unique(labels[mine & (labels >= 2)]):
            pred = labels == label
            tp = float((pred & mine).sum())
            best = max(best, 2 * tp / (pred.sum() + mine.sum()))
        rows.append({"scene": seed + k, "kind": kind, "f": best})
    kinds = sorted({r["kind"] for r in rows})
    return {"f": float(np.mean([r["f"] for r in rows])) if rows else None,
            "by_kind": {c: float(np.mean([r["f"] for r in rows if r["kind"] == c]))
                        for c in kinds}}


def graph_frame_times(frames: int, method: str = "learned", family: str = "occlusion"
                      ) -> list[float]:
    """Milliseconds per frame of graphs/occlusion_repair.yaml on ``frames`` simulated
    scenes of ``family``: the sum of every cell's time on that frame (source and sinks
    included)."""
    from graphkit import RunContext, load_graph
    from graphkit.progress import progress
    from graphkit.schedulers import SequentialScheduler
    graph = load_graph(ROOT / "graphs" / "occlusion_repair.yaml", overrides=[
        f"tabletop/kinect.scenes={frames}", f"classify.method={method}",
        f"tabletop/kinect.family={family}"])
    with tempfile.TemporaryDirectory() as out, progress(frames, "occlusion graph") as step:
        result = SequentialScheduler().run(graph, context=RunContext(out), on_frame=step)
    samples = [c.samples for c in result.stats.cells.values()]
    return [sum(s[i] for s in samples if i < len(s)) * 1e-6 for i in range(frames)]


def evaluate_mosd(files: list[Path], method: str = "learned") -> dict[str, float]:
    from cells.io.pcd import read_pcd
    classify = classifier(method)
    tp = fp = fn = 0
    for path in files:
        cloud = read_pcd(path)
        raw = cloud.labels.astype(np.int64)
        objects = np.where(raw >= 20, raw // 10, np.where(raw > 0, 1, 0))
        z = cloud.points[..., 2]
        truth = np.zeros(objects.shape, bool)
        for dy, dx in DIRECTIONS:
            q = shift(objects, dy, dx, -1)
            zq = shift(z, dy, dx, np.nan)
            with np.errstate(invalid="ignore"):
                truth |= (objects >= 2) & (q >= 2) & (q != objects) & (zq < z)
        pred = classify(cloud.points, objects, registered=True).classes == OCCLUDED
        keep = ~border_mask(objects.shape)
        tp += int((pred & truth & keep).sum())
        fp += int((pred & ~truth & keep).sum())
        fn += int((~pred & truth & keep).sum())
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return {"P": p, "R": r, "scenes": len(files), "true_occluded_pixels": tp + fn}


def mesh_settings(pairs: list[str], parser: argparse.ArgumentParser) -> dict[str, Any]:
    """``--mesh PARAM=V`` pairs as MeshObjects params (values read as YAML), checked."""
    import pydantic
    import yaml

    from cells.occlusion.meshing import MeshObjects
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            parser.error(f"--mesh {pair}: expected PARAM=VALUE")
        out[key] = yaml.safe_load(value)
    try:
        MeshObjects.Params(**out)
    except pydantic.ValidationError as err:
        parser.error(f"--mesh: {err.errors()[0]['loc'][0]}: {err.errors()[0]['msg']}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--family", default="occlusion", choices=("occlusion",
                        "occlusion_wide"), help="the simulated scene family (occlusion_wide: "
                        "shapes and views no choice was made on)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mosd", nargs="*", type=Path,
                        default=[DATA / "learn25.pcd", DATA / "learn29.pcd"])
    parser.add_argument("--unrestricted", action="store_true",
                        help="complete behind every boundary (not only occluded and "
                        "missing ones), for comparison")
    parser.add_argument("--repair", choices=["prior", "convex_hull", "none"],
                        default="prior", help="the completion evaluated: the shape prior "
                        "(CompleteObjects) or a baseline (ConvexHullCompletion, "
                        "NoCompletion)")
    parser.add_argument("--classifier", choices=["rules", "learned"], default="learned",
                        help="the boundary classifier (ClassifyBoundaries' method)")
    parser.add_argument("--graph-frames", type=int, default=10,
                        help="simulated frames the whole graph is timed on (0: not timed)")
    parser.add_argument("--mesh", action="append", default=[], metavar="PARAM=V",
                        help="a MeshObjects param for the meshes scored (method=poisson, "
                        "max_gap_spacings=2); repeatable")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--results", action="store_true", help="also write the JSON "
                        "result, stamped, to docs/results/ (the figures the docs cite)")
    opts = parser.parse_args(argv)
    if opts.graph_frames < 0 or opts.scenes < 1:
        parser.error("--scenes must be at least 1 and --graph-frames at least 0")
    sim, ms = evaluate_sim(opts.scenes, opts.seed, opts.classifier, opts.family)
    mosd = evaluate_mosd([p for p in opts.mosd if p.exists()], opts.classifier)
    comp = evaluate_completion(opts.scenes, opts.seed, restrict=not opts.unrestricted,
                               method=opts.classifier,
                               repair=opts.repair, mesh=mesh_settings(opts.mesh, parser),
                               family=opts.family)
    segmentation = target_segmentation(opts.scenes, opts.seed, opts.family)
    holes = hole_fill_timing()
    graph_ms = (graph_frame_times(opts.graph_frames, opts.classifier, opts.family)
                if opts.graph_frames else [])
    graph_stats = ({"median": float(np.median(graph_ms)), "max": float(np.max(graph_ms)),
                    "frames": len(graph_ms)} if graph_ms else None)
    print(f"{opts.scenes} simulated {opts.family} scenes (seeds {opts.seed}..), boundary "
          f"pixels by class:")
    for name, s in sim.items():
        print(f"  {name:9s} P {s['P']:.3f}  R {s['R']:.3f}  F {s['F']:.3f}  "
              f"({s['true']} true, {s['predicted']} predicted)")
    print(f"mOSD ({mosd['scenes']} scenes) occluded: P {mosd['P']:.3f}  R {mosd['R']:.3f} "
          f"({mosd['true_occluded_pixels']} true pixels)")
    print(f"{ms:.1f} ms per frame for the classification (640x480)")
    print(f"completion ({opts.repair}), {comp['hidden_objects']} of {comp['objects']} objects at least "
          f"20% hidden: Chamfer {1000 * comp['chamfer_before']:.1f} → "
          f"{1000 * comp['chamfer_after']:.1f} mm ({100 * comp['reduction']:.0f}% less), "
          f"F@5mm {comp['f5_before']:.3f} → {comp['f5_after']:.3f}; false fill "
          f"{1e4 * comp['false_fill_area']:.1f} cm² (farther than 1 cm from the truth), "
          f"{1e4 * comp['behind_contours_area']:.1f} cm² of it seen behind true contours")
    print(f"  the meshes written (the points where no valid mesh came): Chamfer "
          f"{1000 * comp['chamfer_after_mesh']:.1f} mm, F@5mm {comp['fscore_after_mesh']:.3f}; "
          f"{100 * comp['worse_share']:.0f}% of the objects worse than their visible points, "
          f"{100 * comp['meshed_share']:.0f}% meshed")
    for kind, k in comp["by_kind"].items():
        print(f"  {kind:10s} ({k['objects']}): Chamfer {1000 * k['chamfer_before']:.1f} → "
              f"points {1000 * k['chamfer_after']:.1f}, mesh "
              f"{1000 * k['chamfer_after_mesh']:.1f} mm")
    print(f"the targets' segmentation (tabletop.yaml): overlap F {segmentation['f']:.3f}; "
          + ", ".join(f"{k} {f:.2f}" for k, f in segmentation["by_kind"].items()))
    print("hole filling and fairing, median ms by hole size (edges): " + ", ".join(
        f"{n}: {ms_:.1f}" for n, ms_ in holes.items()))
    if graph_stats:
        print(f"whole graph (occlusion_repair.yaml), {graph_stats['frames']} simulated "
              f"frames: median {graph_stats['median']:.0f} ms, max {graph_stats['max']:.0f} "
              "ms per frame")
    out = {"hole_fill_ms": holes, "graph_ms_per_frame": graph_stats,
           "boundary_f": {k: v["F"] for k, v in sim.items()}, "classifier": opts.classifier,
           "boundary": sim, "mosd_occluded": mosd, "ms_per_frame": ms,
           "chamfer_before": comp["chamfer_before"], "chamfer_after": comp["chamfer_after"],
           "chamfer_after_mesh": comp["chamfer_after_mesh"],
           "fscore_before": comp["fscore_before"],
           "fscore_after_mesh": comp["fscore_after_mesh"],
           "worse_share": comp["worse_share"], "by_kind": comp["by_kind"],
           "family": opts.family, "seed": opts.seed,
           "target_segmentation_f": segmentation["f"],
           "target_segmentation_by_kind": segmentation["by_kind"],
           "false_fill_area": comp["false_fill_area"],
           "behind_contours_area": comp["behind_contours_area"],
           "completion": {k: v for k, v in comp.items() if k != "rows"},
           "objects": comp["rows"]}
    if opts.json:
        print(json.dumps(out))
    if opts.results:
        from results import save_results
        save_results("eval_occlusion", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
