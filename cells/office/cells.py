"""Office-object cells: plane segmentation, structure removal, parts, recognition.

Wired by ``graphs/office_objects.yaml``: organized planes → floor and walls removed →
parts → part graph matched against furniture patterns → objects with class, score, parts
and box.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, field_validator
from scipy.spatial import cKDTree

from cells.office.parts import PartParams, PartSet, extract_parts
from cells.office.patterns import Match, load_patterns, match_all
from cells.office.structure import Structure, remove_structure
from cells.segmentation.range_planes import (
    PlaneSegment,
    PlaneSegments,
    range_image_normals,
    segment_planes,
)
from cells.types import PointCloud, RGBDFrame
from graphkit import Cell, Input, Output, Params


class RangeImagePlanes(Cell):
    """Planar regions of an organized cloud by the range-image method (Holz et al. 2011):
    smoothed tangent normals, normal clusters on the sphere, offsets, pixel connectivity."""

    inputs = (Input("cloud", PointCloud, "organized (H, W, 3), metres"),)
    outputs = (Output("planes", PlaneSegments, "labels (H, W) 0 none, k plane k−1; planes "
                      "largest first"),)

    class Params(Params):
        sigma: float = Field(1.5, ge=0, description="Gaussian smoothing of the tangent "
                             "vectors, pixels.")
        bin_size: float = Field(0.1, gt=0, le=1, description="Normal-space bin width "
                                "(unit-vector components).")
        merge_angle: float = Field(12.0, gt=0, le=90, description="Normal clusters closer "
                                   "than this merge, degrees.")
        offset_tolerance: float = Field(0.02, gt=0, description="Offset histogram bin "
                                        "separating parallel planes, metres.")
        fit_tolerance: float = Field(0.03, gt=0, description="Largest distance of a pixel "
                                     "from its refitted plane, metres.")
        min_pixels: int = Field(100, ge=3, description="Smallest region, pixels.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        if not cloud.organized:
            self.warn("the cloud is not organized: no planes (RansacPlanes takes "
                      "unorganized clouds)")
            return {"planes": PlaneSegments(np.zeros(cloud.shape, np.int32))}
        p = self.params
        normals = range_image_normals(cloud.points, 1, p.sigma)
        return {"planes": segment_planes(cloud.points, normals, p.bin_size, p.merge_angle,
                                         p.offset_tolerance, p.fit_tolerance,
                                         p.min_pixels)}


class RansacPlanes(Cell):
    """Planes one after another by the table-top pipeline's RANSAC (``ransac_plane``,
    without its axis constraint), each split into pixel-connected pieces on organized
    clouds; the same output as RangeImagePlanes, so they swap."""

    inputs = (Input("cloud", PointCloud, "organized or unorganized, metres"),)
    outputs = (Output("planes", PlaneSegments, "labels of the leading shape; planes "
                      "largest first"),)

    class Params(Params):
        threshold: float = Field(0.02, gt=0, description="Inlier distance, metres.")
        iterations: int = Field(200, ge=1, description="RANSAC hypotheses per plane.")
        max_planes: int = Field(8, ge=1, description="Planes at most.")
        min_pixels: int = Field(100, ge=3, description="Smallest plane piece, points.")
        seed: int = Field(0, ge=0, description="Random seed (repeatable runs).")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        from scipy import ndimage

        from cells.geometry.plane import ransac_plane
        p = self.params
        rng = np.random.default_rng(p.seed)
        flat = cloud.points.reshape(-1, 3)
        left = np.flatnonzero(cloud.valid_mask().reshape(-1))
        planes: list[PlaneSegment] = []
        for _ in range(p.max_planes):
            if len(left) < p.min_pixels:
                break
            found = ransac_plane(flat[left], None, 90.0, p.threshold, p.iterations, rng)
            if found is None:
                break
            normal, offset = found
            dist = np.abs(flat[left] @ normal + offset)
            inl = left[dist < p.threshold]
            if len(inl) < p.min_pixels:
                break
            left = np.setdiff1d(left, inl, assume_unique=True)
            pieces = [inl]
            if cloud.organized:
                mask = np.zeros(len(flat), bool)
                mask[inl] = True
                comp, n = ndimage.label(mask.reshape(cloud.shape))
                comp = comp.reshape(-1)[inl]
                pieces = [inl[comp == c] for c in range(1, n + 1)]
            for piece in pieces:
                if len(piece) >= p.min_pixels:
                    d = flat[piece] @ normal + offset
                    planes.append(PlaneSegment(normal, float(offset), piece,
                                               float(np.sqrt(np.mean(d ** 2)))))
        planes.sort(key=lambda s: -s.size)
        labels = np.zeros(cloud.shape, np.int32)
        for i, s in enumerate(planes):
            labels.reshape(-1)[s.pixels] = i + 1
        return {"planes": PlaneSegments(labels, planes)}


class RemoveStructure(Cell):
    """Floor (by gravity from the sensor pose) and walls (large vertical planes) split off;
    what is left is furniture and clutter."""

    inputs = (Input("cloud", PointCloud, "organized, metres"),
              Input("planes", PlaneSegments, "planar regions of the cloud"),
              Input("frame", RGBDFrame | None, "its camera pose gives gravity and the "
                    "floor height", default=None))
    outputs = (Output("structure", Structure, "floor, walls, rest masks and the "
                      "camera-to-world transform"),)

    class Params(Params):
        max_angle: float = Field(10.0, gt=0, le=45, description="Floor normal within this "
                                 "of up; walls' within this of horizontal, degrees.")
        floor_tolerance: float = Field(0.05, gt=0, description="Floor plane's height "
                                       "within this of z = 0, metres.")
        clearance: float = Field(0.03, ge=0, description="Points lower than this above "
                                 "the floor are floor, metres.")
        wall_height: float = Field(1.0, gt=0, description="Least vertical extent of a "
                                   "wall, metres.")
        wall_width: float = Field(1.0, gt=0, description="Least horizontal extent of a "
                                  "wall, metres.")
        default_up: list[float] = Field([0.0, -1.0, 0.0], min_length=3, max_length=3,
                                        description="'Up' in the camera frame without a "
                                        "pose (the floor is then the largest plane near "
                                        "it).")

    def process(self, cloud: PointCloud, planes: PlaneSegments, frame: RGBDFrame | None
                ) -> dict[str, Any]:
        p = self.params
        if planes.labels.shape != cloud.shape:
            raise ValueError(f"planes are of a cloud of shape {planes.labels.shape}, not "
                             f"{cloud.shape}")
        pose = None if frame is None else frame.pose
        st = remove_structure(cloud.points, planes, pose, np.asarray(p.default_up),
                              p.max_angle, p.floor_tolerance, p.clearance, p.wall_height,
                              p.wall_width)
        if not st.floor.any():
            self.warn("no floor found")
        return {"structure": st}


class ExtractParts(Cell):
    """Furniture parts: large planar regions, then sticks, strips and blobs of the rest
    as Euclidean clusters, each described against gravity."""

    inputs = (Input("cloud", PointCloud, "organized, metres"),
              Input("planes", PlaneSegments, "planar regions of the cloud"),
              Input("structure", Structure, "floor, walls and the rest"))
    outputs = (Output("parts", PartSet, "parts with attributes (world frame) and their "
                      "label image"),)

    Params = PartParams

    def process(self, cloud: PointCloud, planes: PlaneSegments, structure: Structure
                ) -> dict[str, Any]:
        return {"parts": extract_parts(cloud.points, planes, structure, self.params)}


@dataclass(eq=False)
class FurnitureObject:
    """A recognized piece of furniture: class, score (share of its pattern seen), the
    parts and their roles, and an upright box in the world frame (centre, size, yaw)."""

    cls: str
    score: float
    parts: dict[int, str]
    center: np.ndarray
    size: np.ndarray
    yaw: float
    camera_center: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        return {"class": self.cls, "score": round(float(self.score), 4),
                "parts": {str(k): v for k, v in sorted(self.parts.items())},
                "box": {"center": np.round(self.center, 4).tolist(),
                        "size": np.round(self.size, 4).tolist(),
                        "yaw": round(float(self.yaw), 4), "frame": "world"},
                "camera_center": np.round(self.camera_center, 4).tolist()}


def footprint_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre, size (length, width, height) and yaw (radians) of world points (N, 3)."""
    xy = points[:, :2]
    c = xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((xy - c).T)) if len(xy) > 2 else (None, np.eye(2))
    axes = vecs[:, ::-1]
    local = (xy - c) @ axes
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre_xy = c + axes @ ((lo + hi) / 2)
    z0, z1 = points[:, 2].min(), points[:, 2].max()
    size = np.array([hi[0] - lo[0], hi[1] - lo[1], z1 - z0])
    return np.array([*centre_xy, (z0 + z1) / 2]), size, float(np.arctan2(axes[1, 0],
                                                                          axes[0, 0]))


class RecognizeFurniture(Cell):
    """Tables, chairs, stools and shelves from their parts: the part graph matched
    against the YAML patterns (networkx subgraph matching); partly seen objects get partial scores."""

    inputs = (Input("parts", PartSet, "parts of the frame"),)
    outputs = (Output("objects", list, "FurnitureObject per recognized object, best "
                      "first"),)

    class Params(Params):
        patterns: str | None = Field(None, description="Pattern YAML file, relative to "
                                     "the working directory (default: the shipped "
                                     "table, chairs, stools and shelf).")
        touch_distance: float = Field(0.06, gt=0, description="Parts closer than this "
                                      "touch, metres.")
        noise_slack: float = Field(1.0, ge=0, description="A part's heights and extents "
                                   "meet a pattern's ranges within this many standard "
                                   "deviations of the Kinect's depth noise at its range "
                                   "(Nguyen 2012: 6 mm at 2 m, 2 cm at 3.5 m; 0: exact).")
        merge_distance: float = Field(0.35, ge=0, description="Two objects of one class "
                                      "whose box centres are closer than this (metres, "
                                      "horizontally) are one: the lower-scored one's "
                                      "parts join the other.")

        @field_validator("patterns")
        @classmethod
        def _readable(cls, v: str | None) -> str | None:
            load_patterns(v)  # a bad file is refused when the graph is checked
            return v

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._patterns = load_patterns(self.params.patterns)

    def process(self, parts: PartSet) -> dict[str, Any]:
        matches = match_all(parts.parts, self._patterns, self.params.touch_distance,
                            self.params.noise_slack)
        by_id = {q.id: q for q in parts.parts}
        cam = np.linalg.inv(parts.to_world)
        out: list[FurnitureObject] = []
        patterns: dict[int, set[str]] = {}  # per object (id): the patterns it holds
        for m in sorted(matches, key=lambda m: -m.score):
            pts = np.concatenate([by_id[i].points for i in m.roles])
            centre, size, yaw = footprint_box(pts)
            same = next((o for o in out if o.cls == m.name and (np.linalg.norm(
                o.center[:2] - centre[:2]) < self.params.merge_distance or self._joined(
                    m, patterns[id(o)], o, pts, by_id))), None)
            if same is not None:
                patterns[id(same)].add(m.pattern)
                same.parts.update(m.roles)
                pts = np.concatenate([by_id[i].points for i in same.parts])
                same.center, same.size, same.yaw = footprint_box(pts)
                same.camera_center = cam[:3, :3] @ same.center + cam[:3, 3]
                continue
            out.append(FurnitureObject(m.name, m.score, dict(m.roles), centre, size, yaw,
                                       cam[:3, :3] @ centre + cam[:3, 3]))
            patterns[id(out[-1])] = {m.pattern}
        return {"objects": out}

    def _joined(self, match: Match, held: set[str], obj: FurnitureObject,
                points: np.ndarray, by_id: dict[int, Any]) -> bool:
        """Whether ``match`` (its parts' points) is another view of ``obj``: one of the
        two patterns joins the other's, and their parts touch."""
        joins = set(self._patterns[match.pattern].joins)
        if not (joins & held or any(match.pattern in self._patterns[p].joins
                                    for p in held)):
            return False
        theirs = np.concatenate([by_id[i].points for i in obj.parts])
        reach = self.params.touch_distance
        d, _ = cKDTree(theirs).query(points, distance_upper_bound=reach)
        return bool(np.isfinite(d).any())
