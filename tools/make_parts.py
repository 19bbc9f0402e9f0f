"""Write the machined part set: five CAD parts unlike the simulator's bin parts, as binary
STL files in millimetres (as CAD exports them), for ``tools/eval_poses.py --parts machined``.

    python tools/make_parts.py            # writes tests/data/parts/machined/*.stl

The shapes are constructive solid geometry (manifold3d, Lévy et al.'s Manifold library):
a heavy hex nut, a flange with six bolt holes, a U-channel, a gear blank with a keyway, a
shaft with a collar. No pipeline parameter and no training setting was chosen on them:
they are the parts nobody tuned on. The files are committed; this tool says how they
were made (``pip install -e ".[parts]"`` to run it).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "data" / "parts" / "machined"
SEGMENTS = 48  # facets of a full circle


def _parts() -> dict[str, Any]:
    from manifold3d import CrossSection, Manifold

    def cylinder(h: float, r: float, z: float = 0.0) -> Any:
        return Manifold.cylinder(h, r, r, SEGMENTS).translate((0, 0, z))

    hexagon = CrossSection.circle(55 / np.sqrt(3), 6)  # 55 mm across the flats
    nut = hexagon.extrude(29) - cylinder(29, 18)

    flange = cylinder(10, 40) + cylinder(14, 20, 10) - cylinder(24, 10)
    for k in range(6):
        a = 2 * np.pi * k / 6
        flange -= cylinder(10, 4.5).translate((30 * np.cos(a), 30 * np.sin(a), 0))

    u = CrossSection.square((40, 30)) - CrossSection.square((30, 25)).translate((5, 5))
    channel = u.extrude(70)

    teeth = 20
    outline = []
    for k in range(teeth):
        a = 2 * np.pi * k / teeth
        step = 2 * np.pi / teeth
        for frac, r in ((0.0, 27), (0.15, 32), (0.45, 32), (0.6, 27)):
            b = a + frac * step
            outline.append((r * np.cos(b), r * np.sin(b)))
    bore = CrossSection.circle(8, SEGMENTS) + CrossSection.square((5, 5)).translate(
        (6.5, -2.5))
    gear = (CrossSection([outline]) - bore).extrude(12)

    shaft = cylinder(90, 8) + cylinder(10, 17, 25)
    return {"hex_nut": nut, "flange": flange, "u_channel": channel, "gear_blank": gear,
            "shaft_collar": shaft}


def write_stl(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """A binary STL of a triangle mesh (V, 3), (T, 3)."""
    tri = vertices[triangles]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    record = np.zeros(len(tri), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                       ("attr", "<u2")])
    record["n"], record["v"] = normals, tri
    with open(path, "wb") as f:
        f.write(b"graphkit machined part, millimetres".ljust(80, b" "))
        f.write(np.uint32(len(tri)).tobytes())
        f.write(record.tobytes())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args(argv)
    opts.out.mkdir(parents=True, exist_ok=True)
    made = {}
    for name, solid in _parts().items():
        mesh = solid.to_mesh()
        vertices = np.asarray(mesh.vert_properties)[:, :3].astype(np.float64)
        triangles = np.asarray(mesh.tri_verts, np.int64)
        write_stl(opts.out / f"{name}.stl", vertices, triangles)
        extent = np.ptp(vertices, axis=0)
        made[name] = {"triangles": len(triangles), "extent_mm": extent.round(1).tolist(),
                      "volume_mm3": round(float(solid.volume()), 1)}
        print(f"{name}: {len(triangles)} triangles, {extent.round(1).tolist()} mm")
    manifest = {"units": "mm", "symmetric": sorted(made), "source": "tools/make_parts.py",
                "licence": "CC0-1.0 (generated here)",
                "note": "every part has a rotational or mirror symmetry: poses are judged "
                        "with ADD-S"}
    (opts.out / "parts.json").write_text(json.dumps(manifest, indent=1) + "\n")
    if opts.json:
        print(json.dumps(made))
    return 0


if __name__ == "__main__":
    sys.exit(main())
