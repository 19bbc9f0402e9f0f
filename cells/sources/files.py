"""File backends: PCD and PLY point clouds, one frame per file."""

from __future__ import annotations

from abc import abstractmethod
from pathlib import Path

import numpy as np

from cells.errors import DataError
from cells.io.pcd import check_pcd, read_pcd
from cells.sources.base import FrameSource, Sample, expand_paths, frame_from_cloud
from cells.types import GroundTruth, PointCloud


class FileListSource(FrameSource):
    """Frames from a list of files; subclasses read one file into a cloud."""

    suffixes: tuple[str, ...] = ()

    def __init__(self, path: str | list[str] | None):
        self.path = path
        self.files: list[Path] = []

    def open(self) -> None:
        """Find the files and check every header against its file's size, so a bad file
        is refused before the first frame (at about a millisecond a file)."""
        self.files = expand_paths(self.path, self.suffixes)
        for path in self.files:
            self.check_header(path)

    def count(self) -> int:
        return len(self.files)

    @abstractmethod
    def check_header(self, path: Path) -> None:  # pragma: no cover - interface
        """Raise :class:`DataError` naming the file when its header cannot be read or
        declares more than the file holds; reads the header only."""

    @abstractmethod
    def read_cloud(self, path: Path) -> PointCloud:  # pragma: no cover - interface
        """Read one file into a cloud; raise :class:`DataError` naming the file."""

    def read(self, index: int) -> Sample:
        path = self.files[index]
        cloud = self.read_cloud(path)
        truth = GroundTruth(cloud.labels) if cloud.labels is not None else None
        return Sample(frame_from_cloud(cloud, index), cloud, truth)


class PcdSource(FileListSource):
    """PCD files (organized or not); a ``label`` field becomes the ground truth."""

    suffixes = (".pcd",)

    def check_header(self, path: Path) -> None:
        check_pcd(path)

    def read_cloud(self, path: Path) -> PointCloud:
        return read_pcd(path)


class PlySource(FileListSource):
    """PLY point clouds (or the vertices of PLY meshes), read by ``cells/io/ply.py`` (its
    header and counts checked first); unorganized."""

    suffixes = (".ply",)

    def check_header(self, path: Path) -> None:
        from cells.io.ply import read_ply_header
        if not path.is_file():
            raise DataError(f"{path}: not a file")
        read_ply_header(path)

    def read_cloud(self, path: Path) -> PointCloud:
        from cells.io.ply import read_ply
        if not path.is_file():
            raise DataError(f"{path}: not a file")
        try:
            ply = read_ply(path)
        except DataError as err:
            raise DataError(f"{path}: no points could be read ({err})") from err
        if not len(ply.vertices):
            raise DataError(f"{path}: no points could be read (no vertices)")
        normals = None if ply.normals is None else ply.normals.astype(np.float32)
        cloud = PointCloud(ply.vertices.astype(np.float32), ply.colors, normals)
        if not np.isfinite(cloud.points).any():
            raise DataError(f"{path}: holds no finite points")
        return cloud
