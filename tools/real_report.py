"""Run the table-top and office graphs on every real scene and draw what they found.

    python tools/real_report.py                       # ../shared/data (else tests/data)
    python tools/real_report.py --out runs/real --json
    python tools/real_report.py SCENE.pcd ...          # your own recordings

For each organized real scene (the mOSD table tops and PCL's Kinect scenes of
``../shared/data``, or the PCD files given) it writes ``NAME.png``: the colour image
with the table-top labels laid over it (the support plane grey, each object its own
colour, its recognized model and best primitive written at its centroid), beside the
office graph's furniture (each recognized piece's parts coloured by class, its class
and score at its centre). Nothing here is tuned: the graphs run with their defaults,
so the pictures show what a user gets on data the code never saw. ``--json`` prints one
JSON object last with ``scenes``: per scene its ``objects`` (table-top), ``furniture``
(office, class and score) and ``png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from data_paths import real_data

from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
PCL_SCENES = ("milk_cartoon_all_small_clorox", "table_scene_mug_stereo_textured",
              "kinect_frame_laptop_box")
CLASS_COLOURS = {"table": (0.95, 0.55, 0.1), "chair": (0.2, 0.6, 1.0),
                 "shelf": (0.3, 0.8, 0.3)}


def real_scenes() -> list[Path]:
    """The organized real scenes: mOSD's table tops and PCL's Kinect scenes."""
    mosd = sorted(real_data("mosd").glob("learn*.pcd"), key=lambda p: int(p.stem[5:]))
    pcl = [real_data("pcl") / f"{name}.pcd" for name in PCL_SCENES]
    return mosd + [p for p in pcl if p.exists()]


def run(graph: str, files: list[Path], ports: list[str]) -> dict[str, list[Any]]:
    """The values of ``ports`` per file, the graph playing the files back."""
    g = load_graph(ROOT / "graphs" / graph,
                   overrides=["kinect.backend=pcd",
                              "kinect.path=" + json.dumps([str(f) for f in files])])
    with tempfile.TemporaryDirectory() as out:
        return SequentialScheduler().run(g, context=RunContext(out, g.name),
                                         collect=ports).collected


def label_colours(n: int) -> np.ndarray:
    """(n, 3) distinct colours in [0, 1] (golden-angle hues)."""
    import colorsys
    return np.array([colorsys.hsv_to_rgb((k * 0.618034) % 1.0, 0.75, 1.0)
                     for k in range(n)])


def project(point: np.ndarray, shape: tuple[int, int], points: np.ndarray
            ) -> tuple[float, float] | None:
    """(column, row) of a camera-frame point (3,) in an organized cloud's image: the
    camera fitted from the cloud (``Intrinsics.from_cloud``)."""
    from cells.types import Intrinsics
    k = Intrinsics.from_cloud(points)
    if not point[2] > 0:
        return None
    return (k.fx * point[0] / point[2] + k.cx, k.fy * point[1] / point[2] + k.cy)


def draw(path: Path, cloud: Any, labels: np.ndarray, objects: list, detections: list,
         furniture: list, parts: Any) -> None:
    """The scene's two panels as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h, w = cloud.shape
    base = (cloud.colors.astype(float) / 255 if cloud.colors is not None
            else np.repeat(np.nan_to_num(cloud.points[..., 2:3], nan=0.0) / 4.0, 3, -1))
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), dpi=80)
    # table top: plane grey, objects coloured, names at the centroids
    over = base.copy()
    colours = label_colours(int(labels.max()) + 1)
    plane = labels == 1
    over[plane] = 0.5 * over[plane] + 0.5 * np.array([0.55, 0.6, 0.75])
    obj = labels >= 2
    over[obj] = 0.35 * over[obj] + 0.65 * colours[labels[obj]]
    axes[0].imshow(np.clip(over, 0, 1))
    names = {i: d.model for i, d in enumerate(detections)}
    for i, o in enumerate(objects):
        at = project(o.centroid, (h, w), cloud.points)
        if at is not None:
            axes[0].text(*at, f"{names.get(i, '?')}\n({o.primitive})", fontsize=6,
                         ha="center", va="center", color="black",
                         bbox={"facecolor": "white", "alpha": 0.7, "pad": 1, "lw": 0})
    axes[0].set_title(f"table-top: {len(objects)} object(s)", fontsize=8)
    # office: the recognized furniture's parts by class
    over = base.copy()
    if parts is not None and parts.labels.ndim == 2:
        part_img = np.kron(parts.labels, np.ones((h // parts.labels.shape[0],
                                                  w // parts.labels.shape[1]), int))
        part_img = part_img[:h, :w]
        for f in furniture:
            mine = np.isin(part_img, [k + 1 for k in f.parts])
            rgb = np.array(CLASS_COLOURS.get(f.cls, (1.0, 0.2, 0.6)))
            over[mine] = 0.35 * over[mine] + 0.65 * rgb
    axes[1].imshow(np.clip(over, 0, 1))
    for f in furniture:
        at = project(f.camera_center, (h, w), cloud.points)
        if at is not None:
            axes[1].text(*at, f"{f.cls} {f.score:.2f}", fontsize=7, ha="center",
                         color="black",
                         bbox={"facecolor": "white", "alpha": 0.7, "pad": 1, "lw": 0})
    axes[1].set_title(f"office: {len(furniture)} piece(s) of furniture", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle(path.stem, fontsize=9)
    fig.tight_layout()
    import io

    from PIL import Image
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    # a palette of 96 colours: a fifth of the bytes, the same picture to the eye
    Image.open(buffer).convert("RGB").quantize(96).save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", type=Path,
                    help="organized PCD files (default: every real scene)")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "real_report",
                    help="folder of the PNGs (default runs/real_report)")
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args(argv)
    from cells.io.pcd import read_pcd
    files = opts.scenes or real_scenes()
    for f in files:
        if not f.is_file():
            print(f"error: {f}: no such file", file=sys.stderr)
            return 2
    opts.out.mkdir(parents=True, exist_ok=True)
    top = run("tabletop.yaml", files, ["restore.labels", "describe.objects",
                                       "recognize.detections"])
    office = run("office_objects.yaml", files, ["recognize.objects", "parts.parts"])
    report = {}
    for n, f in enumerate(files):
        cloud = read_pcd(f)
        if not cloud.organized:
            print(f"{f.name}: unorganized, skipped (the pictures need its image)")
            continue
        labels = np.asarray(top["restore.labels"][n])
        objects, detections = top["describe.objects"][n], top["recognize.detections"][n]
        furniture, parts = office["recognize.objects"][n], office["parts.parts"][n]
        png = opts.out / f"{f.stem}.png"
        draw(png, cloud, labels, objects, detections, furniture, parts)
        report[f.stem] = {"objects": [d.model for d in detections],
                          "furniture": [{"class": o.cls, "score": round(o.score, 3)}
                                        for o in furniture], "png": str(png)}
        found = ", ".join(d.model for d in detections) or "nothing"
        pieces = ", ".join(o.cls for o in furniture) or "none"
        print(f"{f.stem}: table-top {found}; furniture {pieces} -> {png}")
    if opts.json:
        print(json.dumps({"scenes": report}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
