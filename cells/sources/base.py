"""What every Kinect backend provides: frames read by index, with optional ground truth."""

from __future__ import annotations

import glob
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cells.errors import DataError
from cells.types import GroundTruth, Intrinsics, PointCloud, RGBDFrame


@dataclass
class Sample:
    """One frame from a backend: the RGB-D frame (None for an unorganized cloud), the
    cloud (organized when the frame is), ground truth (None when unknown)."""

    frame: RGBDFrame | None
    cloud: PointCloud
    truth: GroundTruth | None = None
    timestamp: float | None = None  # seconds, as recorded; None when unknown


class FrameSource(ABC):
    """A backend. ``open`` does the I/O set-up; ``read(i)`` returns frame ``i`` (0-based)."""

    def open(self) -> None:
        """Acquire files or devices; raise :class:`DataError`/:class:`DeviceError`."""

    @abstractmethod
    def count(self) -> int | None:  # pragma: no cover - interface
        """Number of frames, or None for an endless stream."""

    @abstractmethod
    def read(self, index: int) -> Sample:  # pragma: no cover - interface
        """Frame ``index``; ``IndexError`` past the end."""

    def close(self) -> None:
        """Release what ``open`` acquired."""

    def problems(self) -> list[tuple[str, int]]:
        """Bad input skipped since the last call: (message, how many). None by default."""
        return []


def expand_paths(path: str | list[str] | None, suffixes: tuple[str, ...]) -> list[Path]:
    """Files named by ``path``: a file, a folder (its files with ``suffixes``), a glob, or a
    list of those; sorted within each entry. Raises :class:`DataError` when none exist."""
    if path is None:
        raise DataError("this backend needs 'path' (a file, folder, glob or list of them)")
    entries = [path] if isinstance(path, str) else list(path)
    files: list[Path] = []
    for entry in entries:
        p = Path(entry).expanduser()
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in suffixes)
            if not found:
                raise DataError(f"folder '{entry}' holds no {'/'.join(suffixes)} files")
            files += found
        elif any(ch in entry for ch in "*?["):
            found = sorted(Path(f) for f in glob.glob(str(p)))
            if not found:
                raise DataError(f"no files match '{entry}'")
            files += found
        elif p.exists():
            files.append(p)
        else:
            raise DataError(f"file '{entry}' does not exist")
    return files


def estimate_intrinsics(points: np.ndarray) -> Intrinsics:
    """Pinhole intrinsics that project an organized cloud (H, W, 3) onto its own grid,
    by least squares of u = fx·x/z + cx and v = fy·y/z + cy over the finite points.
    Falls back to the Kinect v1 intrinsics when fewer than 10 points are finite."""
    h, w = points.shape[:2]
    z = points[..., 2]
    valid = (z > 0) & np.isfinite(z) & np.isfinite(points[..., 0]) & np.isfinite(
        points[..., 1])
    if np.count_nonzero(valid) < 10:
        return Intrinsics.kinect_v1(w, h)
    rows, cols = np.nonzero(valid)
    z = z[valid].astype(np.float64)
    xs = points[..., 0][valid] / z
    ys = points[..., 1][valid] / z
    fx, cx = _line_fit(xs, cols)
    fy, cy = _line_fit(ys, rows)
    if not (fx > 0 and fy > 0):
        return Intrinsics.kinect_v1(w, h)
    return Intrinsics(w, h, float(fx), float(fy), float(cx), float(cy))


def _line_fit(t: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """Least-squares slope and intercept of u = a·t + b (closed form: a few sums, not a
    QR of an (N, 2) matrix)."""
    n = float(len(t))
    st, su = float(t.sum()), float(u.sum())
    stt, stu = float(t @ t), float(t @ u.astype(np.float64))
    det = n * stt - st * st
    if det <= 0:
        return 0.0, 0.0
    a = (n * stu - st * su) / det
    return a, (su - a * st) / n


def frame_from_cloud(cloud: PointCloud, index: int, timestamp: float = 0.0
                     ) -> RGBDFrame | None:
    """An RGB-D frame (depth = z) from an organized cloud; None for an unorganized one."""
    if not cloud.organized:
        return None
    depth = np.where(cloud.valid_mask(), cloud.points[..., 2], np.nan).astype(np.float32)
    return RGBDFrame(depth, estimate_intrinsics(cloud.points), cloud.colors, None,
                     timestamp, index)
