"""Compare the simulator with a real Kinect frame on a flat floor patch at about 1 m.

Finds the floor of ``../shared/data/pcl/kinect_frame_laptop_box.pcd`` by RANSAC, picks the
40×40 px window whose floor points are nearest 1 m away (every valid point in it on the
floor), and measures there the share of valid pixels and the std of the points about
their own best-fit plane. It then places a simulated Kinect (same intrinsics, the same
height and tilt above a floor) and measures the same window over several noise seeds.
``--json`` prints one JSON object last with ``real_std_mm``, ``sim_std_mm``,
``real_valid``, ``sim_valid``, ``range_m``, ``incidence_deg``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cells.io.pcd import read_pcd
from cells.sim.kinect_model import KinectNoise, expected_std
from cells.sim.render import SceneRenderer
from cells.sim.scene import Camera, Scene, SceneObject, box_part, translation
from cells.sources.base import estimate_intrinsics

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "pcl" / \
    "kinect_frame_laptop_box.pcd"
WINDOW = 40


def floor_plane(points: np.ndarray) -> np.ndarray:
    """(a, b, c, d) of the dominant plane, normal pointing towards the camera."""
    from cells.o3d import open3d as o3d
    valid = np.isfinite(points).all(-1)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[valid].astype(float)))
    o3d.utility.random.seed(0)
    plane, _ = pc.segment_plane(distance_threshold=0.01, ransac_n=3, num_iterations=1000)
    plane = np.asarray(plane)
    return -plane if plane[3] < 0 else plane  # camera origin on the positive side


def pick_window(points: np.ndarray, plane: np.ndarray, target: float) -> tuple[int, int]:
    """Top-left (row, col) of the window nearest ``target`` m, all valid points on the floor."""
    valid = np.isfinite(points).all(-1)
    res = np.abs(points @ plane[:3] + plane[3])
    rng_m = np.linalg.norm(points, axis=-1)
    best, where = np.inf, None
    h, w = valid.shape
    for r in range(0, h - WINDOW, 8):
        for c in range(0, w - WINDOW, 8):
            v = valid[r:r + WINDOW, c:c + WINDOW]
            if v.mean() < 0.5 or (res[r:r + WINDOW, c:c + WINDOW][v] > 0.03).any():
                continue
            score = abs(float(np.median(rng_m[r:r + WINDOW, c:c + WINDOW][v])) - target)
            if score < best:
                best, where = score, (r, c)
    if where is None:
        raise SystemExit("no floor window found")
    return where


def patch_stats(points: np.ndarray, r: int, c: int) -> dict[str, float]:
    """Valid share, std about the best-fit plane (m), median range (m) of a window."""
    patch = points[r:r + WINDOW, c:c + WINDOW].reshape(-1, 3)
    valid = np.isfinite(patch).all(-1)
    p = patch[valid].astype(np.float64)
    centred = p - p.mean(0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    return {"valid": float(valid.mean()), "std": float((centred @ normal).std()),
            "range": float(np.median(np.linalg.norm(p, axis=1))),
            "normal": normal}


def sim_floor_frame(plane: np.ndarray, intrinsics: object, seed: int) -> np.ndarray:
    """Organized points of a simulated floor seen as the real camera saw its floor."""
    from scipy.spatial.transform import Rotation
    up_cam = plane[:3] / np.linalg.norm(plane[:3])  # floor normal towards the camera
    rot, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up_cam])
    pose = np.eye(4)
    pose[:3, :3] = rot.as_matrix()
    pose[:3, 3] = (0.0, 0.0, plane[3] / np.linalg.norm(plane[:3]))
    camera = Camera(pose=pose.tolist(), width=intrinsics.width, height=intrinsics.height,
                    focal=float(intrinsics.fx))
    floor = SceneObject(name="floor", role="support", parts=[box_part(30, 30, 0.02)],
                        pose=translation(0, 0, -0.01).tolist(), color=[0.5, 0.5, 0.5])
    frame, _ = SceneRenderer(Scene(camera=camera, objects=[floor])).render(
        KinectNoise(), np.random.default_rng(seed), truth=False)
    return frame.to_cloud().points


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pcd", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--range", type=float, default=1.0, help="target range, m")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    opts = parser.parse_args(argv)
    real = read_pcd(opts.pcd).points
    plane = floor_plane(real)
    r, c = pick_window(real, plane, opts.range)
    rs = patch_stats(real, r, c)
    k = estimate_intrinsics(real)
    sims = [patch_stats(sim_floor_frame(plane, k, s), r, c) for s in range(opts.seeds)]
    sim_std = float(np.mean([s["std"] for s in sims]))
    sim_valid = float(np.mean([s["valid"] for s in sims]))
    centre = real[r + WINDOW // 2, c + WINDOW // 2]
    ray = centre / np.linalg.norm(centre)
    incidence = float(np.degrees(np.arccos(abs(ray @ plane[:3] / np.linalg.norm(plane[:3])))))
    model = expected_std(rs["range"], np.radians(incidence), float(k.fx))
    print(f"floor window rows {r}-{r + WINDOW}, cols {c}-{c + WINDOW}: range "
          f"{rs['range']:.2f} m, incidence {incidence:.0f}°, camera height "
          f"{plane[3]:.2f} m")
    print(f"{'':<10}{'std mm':>9}{'valid':>8}")
    print(f"{'real':<10}{1e3 * rs['std']:>9.2f}{rs['valid']:>8.1%}")
    print(f"{'sim':<10}{1e3 * sim_std:>9.2f}{sim_valid:>8.1%}   (mean of {opts.seeds} seeds)")
    print(f"(model axial std at that range and angle, with quantization: "
          f"{1e3 * model:.2f} mm along the ray)")
    if opts.json:
        print(json.dumps({"real_std_mm": 1e3 * rs["std"], "sim_std_mm": 1e3 * sim_std,
                          "real_valid": rs["valid"], "sim_valid": sim_valid,
                          "range_m": rs["range"], "incidence_deg": incidence,
                          "window": [r, c, WINDOW], "model_std_mm": 1e3 * model}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
