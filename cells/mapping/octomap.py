"""3D occupancy mapping with OctoMap (Hornung et al., Autonomous Robots 2013) through
``pyoctomap``: each frame's points are inserted as rays from the sensor origin, so cells
along a ray become more free and its end cell more occupied (log-odds, clamped)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from cells.mapping.registration import reliable_points
from cells.sinks.paths import check_prefix
from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params

FREE, OCCUPIED, UNKNOWN = 0, 1, -1


class OccupancyMap:
    """A live OctoMap octree: query cells, export occupied centres, save ``.bt``."""

    def __init__(self, resolution: float, prob_hit: float, prob_miss: float,
                 clamp_min: float, clamp_max: float, occupancy: float = 0.5):
        import pyoctomap
        self.tree = pyoctomap.OcTree(resolution)
        self.tree.setOccupancyThres(occupancy)
        self.tree.setProbHit(prob_hit)
        self.tree.setProbMiss(prob_miss)
        self.tree.setClampingThresMin(clamp_min)
        self.tree.setClampingThresMax(clamp_max)
        self.resolution = resolution
        self.frames = 0
        self._settings = (resolution, prob_hit, prob_miss, clamp_min, clamp_max, occupancy)

    def insert(self, points: np.ndarray, origin: np.ndarray, max_range: float) -> None:
        """Rays from ``origin`` (3,) to world points (N, 3), metres."""
        if len(points):
            self.tree.insertPointCloud(np.ascontiguousarray(points, np.float64),
                                       np.asarray(origin, np.float64), max_range)
        self.frames += 1

    def query(self, points: np.ndarray) -> np.ndarray:
        """int8 per world point (N, 3): 1 occupied, 0 free, −1 unknown."""
        out = np.full(len(points), UNKNOWN, np.int8)
        for i, p in enumerate(np.asarray(points, np.float64)):
            node = self.tree.search(p)
            if node is not None:
                out[i] = OCCUPIED if self.tree.isNodeOccupied(node) else FREE
        return out

    def occupied_centers(self) -> np.ndarray:
        """(M, 3) float64 centres of the occupied leaves, metres.

        From the leaf iterator (each leaf's own centre), not ``extractPointCloud``, whose
        points sit half a cell off the cells' centres in pyoctomap 1.2."""
        tree = self.tree
        out = [leaf.getCoordinate() for leaf in tree.begin_leafs()
               if tree.isNodeOccupied(leaf.current_node)]
        return np.asarray(out, np.float64).reshape(-1, 3)

    def __eq__(self, other: object) -> bool:
        """The same resolution, frames and occupied cells."""
        if not isinstance(other, OccupancyMap):
            return NotImplemented
        a, b = self.occupied_centers(), other.occupied_centers()
        return (self.resolution == other.resolution and self.frames == other.frames
                and a.shape == b.shape
                and bool(np.array_equal(a[np.lexsort(a.T)], b[np.lexsort(b.T)])))

    __hash__ = None  # type: ignore[assignment]  # a live, changing map

    def __deepcopy__(self, memo: dict) -> OccupancyMap:
        """A separate map with the same settings and cells (through OctoMap's binary
        format: the octree itself cannot be pickled)."""
        import os
        import tempfile
        copy = OccupancyMap(*self._settings)
        fd, path = tempfile.mkstemp(suffix=".bt")
        os.close(fd)
        try:
            self.tree.writeBinary(path)
            copy.tree.readBinary(path)
        finally:
            os.unlink(path)
        copy.frames = self.frames
        return copy

    def save(self, path: str | Path) -> None:
        """Write the tree as an OctoMap binary ``.bt`` file (octovis, ROS octomap)."""
        self.tree.writeBinary(str(path))

    def __graphkit_preview__(self) -> dict[str, Any]:
        from graphkit.preview import points_preview
        return {"title": f"occupied cells ({self.frames} frames)",
                **points_preview(self.occupied_centers())}


class OctoMapper(Cell):
    """Insert every frame into one OctoMap from its sensor pose (the registered one),
    optionally leaving the floor out; write ``.bt`` and the occupied cell centres as a PCD
    when the run ends."""

    sequential = True
    inputs = (Input("cloud", PointCloud, "organized or unorganized, camera frame, metres"),
              Input("pose", np.ndarray, "(4, 4) camera-to-world pose placing the sensor: "
                    "RegisterFrames.pose"))
    outputs = (Output("map", OccupancyMap, "the live map (the same object every frame)"),)

    class Params(Params):
        resolution: float = Field(0.025, gt=0.001, description="Leaf size, metres.")
        prob_hit: float = Field(0.7, gt=0.5, lt=1, description="Occupancy probability of "
                                "a ray's end cell.")
        prob_miss: float = Field(0.4, gt=0, lt=0.5, description="Occupancy probability of "
                                 "cells a ray passes.")
        clamp_min: float = Field(0.12, gt=0, lt=0.5, description="Lower clamping "
                                 "threshold (probability).")
        clamp_max: float = Field(0.97, gt=0.5, lt=1, description="Upper clamping "
                                 "threshold (probability).")
        occupancy: float = Field(0.5, gt=0, lt=1, description="A cell above this "
                                 "probability is occupied (OctoMap's occupancy "
                                 "threshold; higher asks for more hits).")
        max_range: float = Field(4.0, gt=0, description="Points farther than this are "
                                 "left out (their noise grows with the square of "
                                 "range), m.")
        edge_margin: int = Field(2, ge=0, description="Pixels beside depth jumps left "
                                 "out (mixed pixels), pixels.")
        filter_ground: bool = Field(False, description="Leave points lower than "
                                    "ground_clearance (world z) out of the map.")
        ground_clearance: float = Field(0.04, ge=0, description="Metres above z = 0.")
        file: str | None = Field("map.bt", description="OctoMap file written at the end, "
                                 "in the run folder (null: none).")
        cloud_file: str | None = Field("map_occupied.pcd", description="Occupied centres "
                                       "as PCD at the end (null: none).")

        _files = field_validator("file", "cloud_file")(classmethod(
            lambda cls, v: v if v is None else check_prefix(v)))

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self.map: OccupancyMap | None = None

    def start(self) -> None:
        p = self.params
        self.map = OccupancyMap(p.resolution, p.prob_hit, p.prob_miss, p.clamp_min,
                                p.clamp_max, p.occupancy)

    def process(self, cloud: PointCloud, pose: np.ndarray) -> dict[str, Any]:
        from cells.o3d import open3d as o3d
        pose = np.asarray(pose, np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"pose must be a finite 4x4 matrix; got shape {pose.shape}")
        p = self.params
        pts = reliable_points(cloud, p.max_range, p.edge_margin)
        world = pts @ pose[:3, :3].T.astype(np.float32) + pose[:3, 3].astype(np.float32)
        if p.filter_ground:
            world = world[world[:, 2] > p.ground_clearance]
        # One ray per occupied leaf is as good as one per pixel and far cheaper.
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(world.astype(np.float64)))
        world = np.asarray(pc.voxel_down_sample(p.resolution / 2).points)
        self.map.insert(world, pose[:3, 3], -1.0)
        return {"map": self.map}

    def stop(self) -> None:
        if self.map is None or self.context is None or not self.map.frames:
            return
        p = self.params
        if p.file:
            self.map.save(self.context.output_path(p.file))
        if p.cloud_file:
            from cells.io.pcd import write_pcd
            write_pcd(self.context.output_path(p.cloud_file),
                      PointCloud(self.map.occupied_centers().astype(np.float32)))
