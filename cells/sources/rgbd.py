"""RGB-D image folders: depth PNGs (millimetres, or TUM's 1/5000 m) with color and intrinsics.

Two layouts are read:

* TUM RGB-D: ``depth.txt`` and ``rgb.txt`` list ``timestamp path`` lines; color frames are
  associated to depth frames by nearest timestamp (within 20 ms);
* plain: ``depth/*.png`` and, optionally, ``color/*.png`` (or ``rgb/``) paired by sorted
  order.

Intrinsics come from ``intrinsics.json`` (``{"width", "height", "fx", "fy", "cx", "cy"}``)
in the folder, or from the ``intrinsics`` param (a JSON path, or ``kinect_v1``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cells.errors import DataError
from cells.sources.base import FrameSource, Sample
from cells.types import Intrinsics, RGBDFrame

DEPTH_SCALES = {"mm": 1000.0, "tum": 5000.0}
MAX_ASSOCIATION_S = 0.02


def read_image(path: Path) -> np.ndarray:
    """A PNG/JPEG as a numpy array (uint16 depth or uint8 color), via Open3D."""
    from cells.o3d import open3d as o3d
    if not path.is_file():
        raise DataError(f"image '{path}' does not exist")
    img = o3d.io.read_image(str(path))
    arr = np.asarray(img)
    if arr.size == 0:
        raise DataError(f"{path}: not a readable image")
    return arr


def _read_list(path: Path) -> list[tuple[float, Path]]:
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        try:
            out.append((float(parts[0]), path.parent / parts[1]))
        except (ValueError, IndexError) as err:
            raise DataError(f"{path}:{n}: expected 'timestamp file', got '{line}'") from err
    return out


def load_intrinsics(folder: Path, spec: str | None, width: int, height: int) -> Intrinsics:
    if spec == "kinect_v1":
        return Intrinsics.kinect_v1(width, height)
    path = Path(spec) if spec else folder / "intrinsics.json"
    try:
        data = json.loads(path.read_text())
        k = Intrinsics(int(data["width"]), int(data["height"]), float(data["fx"]),
                       float(data["fy"]), float(data["cx"]), float(data["cy"]))
    except FileNotFoundError:
        raise DataError(f"no intrinsics: write {path} with width, height, fx, fy, cx, cy, "
                        "or set the param intrinsics: kinect_v1") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise DataError(f"{path}: bad intrinsics ({err})") from err
    if (k.width, k.height) != (width, height):
        raise DataError(f"{path}: intrinsics are for {k.width}x{k.height} but the depth "
                        f"images are {width}x{height}")
    return k


class RgbdFolderSource(FrameSource):
    """Depth (+ color) image pairs from a TUM-style or plain folder."""

    def __init__(self, folder: str | None, depth_scale: float | str = "mm",
                 intrinsics: str | None = None):
        if folder is None:
            raise DataError("the rgbd backend needs 'path': a folder of depth images")
        self.folder = Path(folder)
        self.scale = DEPTH_SCALES.get(depth_scale, depth_scale) if isinstance(
            depth_scale, str) else float(depth_scale)
        if not isinstance(self.scale, float):
            raise DataError(f"depth_scale must be 'mm', 'tum' or a number; got {depth_scale}")
        self.intrinsics_spec = intrinsics
        self.pairs: list[tuple[float, Path, Path | None]] = []
        self.intrinsics: Intrinsics | None = None

    def open(self) -> None:
        f = self.folder
        if not f.is_dir():
            raise DataError(f"rgbd folder '{f}' does not exist")
        if (f / "depth.txt").exists():
            depth = _read_list(f / "depth.txt")
            color = _read_list(f / "rgb.txt") if (f / "rgb.txt").exists() else []
            stamps = np.array([t for t, _ in color])
            for t, d in depth:
                c = None
                if len(stamps):
                    i = int(np.argmin(np.abs(stamps - t)))
                    if abs(stamps[i] - t) <= MAX_ASSOCIATION_S:
                        c = color[i][1]
                self.pairs.append((t, d, c))
        else:
            depth_dir = f / "depth"
            if not depth_dir.is_dir():
                raise DataError(f"'{f}' has neither depth.txt (TUM layout) nor a depth/ "
                                "folder")
            depths = sorted(depth_dir.glob("*.png"))
            color_dir = next((f / n for n in ("color", "rgb") if (f / n).is_dir()), None)
            colors = sorted(color_dir.glob("*.png")) if color_dir else []
            if colors and len(colors) != len(depths):
                raise DataError(f"'{f}': {len(depths)} depth images but {len(colors)} "
                                "color images")
            self.pairs = [(i / 30.0, d, colors[i] if colors else None)
                          for i, d in enumerate(depths)]
        if not self.pairs:
            raise DataError(f"'{f}' holds no depth images")

    def count(self) -> int:
        return len(self.pairs)

    def read(self, index: int) -> Sample:
        t, dpath, cpath = self.pairs[index]
        raw = read_image(dpath)
        if raw.ndim != 2 or raw.dtype != np.uint16:
            raise DataError(f"{dpath}: depth must be a 16-bit single-channel PNG; got "
                            f"{raw.dtype} {raw.shape}")
        h, w = raw.shape
        if self.intrinsics is None:
            self.intrinsics = load_intrinsics(self.folder, self.intrinsics_spec, w, h)
        depth = np.where(raw > 0, raw.astype(np.float32) / np.float32(self.scale), np.nan)
        color = None
        if cpath is not None:
            color = read_image(cpath)
            if color.shape[:2] != (h, w):
                raise DataError(f"{cpath}: color is {color.shape[1]}x{color.shape[0]}, "
                                f"depth is {w}x{h}")
            color = color[..., :3] if color.ndim == 3 else np.repeat(color[..., None], 3, 2)
        frame = RGBDFrame(depth.astype(np.float32), self.intrinsics, color, None, t, index)
        return Sample(frame, frame.to_cloud(), None, t)
