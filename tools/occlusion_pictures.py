"""Draw the occlusion repair's meshes on real scenes: a front and a side view per scene.

    python tools/occlusion_pictures.py                    # 5 mOSD scenes of ../shared/data
    python tools/occlusion_pictures.py --out runs/occ_pictures --json
    python tools/occlusion_pictures.py SCENE.pcd ...       # your own recordings

Runs ``graphs/occlusion_repair.yaml`` with its defaults on each organized PCD (registered
to the colour camera, as the mOSD clouds are, unless ``--unregistered``) and writes
``NAME.png``: the colour image, then the repaired meshes (each object its own colour,
shaded by its normals) seen from the camera (front) and from the side (the view turned
90° about the support plane's normal), the scene's measured points grey behind them.
Nothing is tuned here: the pictures show what a user gets on data the code never saw.
``--json`` prints one JSON object last with ``scenes``: per scene its ``png`` and per
object its ``label``, ``primitive``, ``added_points`` and mesh ``triangles``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from data_paths import real_data
from real_report import label_colours

from graphkit import RunContext, load_graph
from graphkit.errors import GraphkitError
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("learn0", "learn6", "learn25", "learn29", "learn37")  # stacked, occluded, round


def repair(scene: Path, registered: bool) -> dict[str, Any]:
    """The graph's cloud, plane, meshes and report on one PCD."""
    graph = load_graph(ROOT / "graphs" / "occlusion_repair.yaml", overrides=[
        "tabletop/kinect.backend=pcd", f"tabletop/kinect.path={scene}",
        f"classify.registered={str(registered).lower()}"])
    with tempfile.TemporaryDirectory() as out:
        got = SequentialScheduler().run(
            graph, context=RunContext(out, graph.name),
            collect=["tabletop/organize.cloud", "tabletop/plane.plane", "mesh.meshes",
                     "complete.report"]).collected
    names = {"tabletop/organize.cloud": "organized", "tabletop/plane.plane": "plane",
             "mesh.meshes": "mesh", "complete.report": "report"}
    return {names[k]: v[0] for k, v in got.items()}


def _view(ax: Any, pts: np.ndarray, meshes: list, rotate: np.ndarray, title: str) -> None:
    """Project the scene points (grey) and the meshes (shaded, painter's order) with
    ``rotate`` (3, 3) applied; image x right, y up."""
    from matplotlib.collections import PolyCollection
    p = pts @ rotate.T
    ax.scatter(p[:, 0], -p[:, 1], s=0.2, c="0.75", linewidths=0)
    colours = label_colours(len(meshes) + 1)[1:]
    polys, faces = [], []
    for m, colour in zip(meshes, colours):
        v = m.mesh.vertices @ rotate.T
        tri = v[m.mesh.triangles]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        light = 0.35 + 0.65 * np.abs(normal[:, 2])  # lit from the viewer
        polys.append(tri)
        faces.append((light[:, None] * colour[None, :], tri[:, :, 2].mean(axis=1)))
    if polys:
        tri = np.concatenate(polys)
        colour = np.concatenate([f[0] for f in faces])
        depth = np.concatenate([f[1] for f in faces])
        order = np.argsort(-depth)  # far first: the near faces drawn over them
        flat = tri[order][:, :, :2] * [1, -1]
        ax.add_collection(PolyCollection(flat, facecolors=np.clip(colour[order], 0, 1),
                                         edgecolors="none"))
    if meshes:
        allv = np.concatenate([m.mesh.vertices for m in meshes]) @ rotate.T
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        pad = 0.25 * max(hi[0] - lo[0], hi[1] - lo[1]) + 0.02
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(-hi[1] - pad, -lo[1] + pad)
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.axis("off")


def side_rotation(normal: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation by 90° about the plane normal ``normal``, so the camera's depth
    axis becomes the image's horizontal (Rodrigues at 90°: I + K + K²)."""
    n = normal / np.linalg.norm(normal)
    k = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + k + k @ k


def draw(scene: Path, got: dict[str, Any], out: Path) -> Path:
    """Write ``out/NAME.png`` for one scene; returns its path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cloud, plane, meshes = got["organized"], got["plane"], got["mesh"] or []
    pts = cloud.points[cloud.valid_mask()].astype(np.float64)[::7]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    if cloud.colors is not None:
        axes[0].imshow(cloud.colors)
    axes[0].set_title(scene.stem)
    axes[0].axis("off")
    _view(axes[1], pts, meshes, np.eye(3), "repaired meshes, front")
    if meshes and plane is not None:
        centre = np.concatenate([m.mesh.vertices for m in meshes]).mean(axis=0)
        rot = side_rotation(plane.normal.astype(np.float64))

        def turn(a: np.ndarray) -> np.ndarray:  # about the meshes' centre
            return (a - centre) @ rot.T + centre

        turned = [replace(m, mesh=replace(m.mesh, vertices=turn(m.mesh.vertices)))
                  for m in meshes]
        near = pts[np.linalg.norm(pts - centre, axis=1) < 0.5]
        _view(axes[2], turn(near), turned, np.eye(3), "side (turned 90° about up)")
    else:
        axes[2].axis("off")
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{scene.stem}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", type=Path,
                        help="organized PCDs (default: 5 mOSD scenes)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "occlusion")
    parser.add_argument("--unregistered", action="store_true", help="the clouds are "
                        "not registered to the colour camera (mOSD's are)")
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    if opts.scenes:
        scenes = opts.scenes
        missing = [s for s in scenes if not s.is_file()]
        if missing:
            print(f"error: no such file: {missing[0]}", file=sys.stderr)
            return 2
    else:  # those of the five a clone without ../shared carries (tests/data/mosd)
        scenes = [real_data("mosd") / f"{s}.pcd" for s in SCENES]
        scenes = [s for s in scenes if s.is_file()]
        if not scenes:
            print(f"error: none of {', '.join(SCENES)} in {real_data('mosd')}",
                  file=sys.stderr)
            return 2
    rows = []
    for scene in scenes:
        try:
            got = repair(scene, registered=not opts.unregistered)
        except GraphkitError as exc:  # an unreadable file: named, the pictures so far kept
            print(f"error: {scene}: {exc}", file=sys.stderr)
            return 2
        png = draw(scene, got, opts.out)
        triangles = {m.label: len(m.mesh.triangles) for m in got["mesh"] or []}
        objects = [{"label": r["label"], "primitive": r["primitive"],
                    "added_points": r["added_points"],
                    "triangles": triangles.get(r["label"], 0)} for r in got["report"]]
        rows.append({"scene": scene.stem, "png": str(png), "objects": objects})
        print(f"{scene.stem}: {len(objects)} objects, "
              f"{sum(1 for o in objects if o['triangles'])} meshed -> {png}")
    if opts.json:
        print(json.dumps({"scenes": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
