"""Keypoint and descriptor cells for recognition, swappable within each kind (same ports).

Keypoint cells pick keypoints on the scene and on every model; descriptor cells describe
both. Model results are cached in the model set (and its database) under the recipe —
the cells and params that made them — so they are computed once.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from cells.features import descriptors as desc
from cells.features import keypoints as kp
from cells.models.modelset import Features, ModelSet
from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params

FEATURES_DOC = "scene points, normals and keypoint indices (descriptors once described)"
MODEL_FEATURES_DOC = "model name -> the same for each model"


def scene_rows(cloud: PointCloud) -> np.ndarray:
    """bool (rows · cols,): the points of a cloud with a finite point and normal."""
    if cloud.normals is None:
        raise ValueError("the cloud has no normals: put a Normals cell before this one")
    return (np.isfinite(cloud.points.reshape(-1, 3)).all(axis=1)
            & np.isfinite(cloud.normals.reshape(-1, 3)).all(axis=1))


def scene_arrays(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray]:
    """The finite points with finite normals of a cloud (``scene_rows``), (N, 3) float64
    each."""
    ok = scene_rows(cloud)
    return (cloud.points.reshape(-1, 3)[ok].astype(np.float64),
            cloud.normals.reshape(-1, 3)[ok].astype(np.float64))


class KeypointCell(Cell):
    """Base of keypoint cells: ``detect(points, normals, on_model)`` gives indices."""

    abstract = True
    inputs = (Input("cloud", PointCloud, "scene with normals (unorganized or organized), m"),
              Input("models", ModelSet, "the models to recognize"))
    outputs = (Output("features", Features, FEATURES_DOC),
               Output("model_features", dict, MODEL_FEATURES_DOC))

    def detect(self, points: np.ndarray, normals: np.ndarray, on_model: bool) -> np.ndarray:
        raise NotImplementedError

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._memo: dict[tuple[str, str], dict[str, np.ndarray]] = {}  # model keypoints

    def start(self) -> None:
        self._memo = {}

    def process(self, cloud: PointCloud, models: ModelSet) -> dict[str, Any]:
        recipe = {"keypoints": type(self).name, **self.params.model_dump()}
        pts, nrm = scene_arrays(cloud)
        scene = Features(pts, nrm, self.detect(pts, nrm, False) if len(pts) else
                         np.zeros(0, np.int64), recipe=recipe)
        if len(scene.keypoints) == 0:
            self.warn("no scene keypoints")
        model_features = {}
        for m in models:
            got = models.cached(m.name, recipe, lambda m=m: {
                "keypoints": self.detect(m.points, m.normals, True)}, self._memo)
            model_features[m.name] = Features(m.points, m.normals, got["keypoints"],
                                              recipe=recipe)
        return {"features": scene, "model_features": model_features}


class UniformKeypoints(KeypointCell):
    """Uniform sampling: one keypoint per voxel, the point nearest its centroid."""

    class Params(Params):
        scene_radius: float = Field(0.01, gt=0, description="Voxel size on the scene, m.")
        model_radius: float = Field(0.006, gt=0, description="Voxel size on models, m.")

    def detect(self, points: np.ndarray, normals: np.ndarray, on_model: bool) -> np.ndarray:
        r = self.params.model_radius if on_model else self.params.scene_radius
        return kp.uniform_keypoints(points, r)


class ISSKeypoints(KeypointCell):
    """Intrinsic shape signature keypoints (Open3D)."""

    class Params(Params):
        salient_radius: float = Field(0.012, gt=0, description="Neighbourhood radius, m.")
        non_max_radius: float = Field(0.006, gt=0, description="Non-maximum suppression "
                                      "radius, m.")
        gamma_21: float = Field(0.975, gt=0, le=1, description="Max λ2/λ1 ratio.")
        gamma_32: float = Field(0.975, gt=0, le=1, description="Max λ3/λ2 ratio.")
        min_neighbors: int = Field(5, ge=3, description="Minimum neighbours of a keypoint.")

    def detect(self, points: np.ndarray, normals: np.ndarray, on_model: bool) -> np.ndarray:
        p = self.params
        return kp.iss_keypoints(points, p.salient_radius, p.non_max_radius, p.gamma_21,
                                p.gamma_32, p.min_neighbors)


class SIFTKeypoints(KeypointCell):
    """3D SIFT: difference-of-Gaussians extrema of the curvature in a scale space."""

    class Params(Params):
        min_scale: float = Field(0.004, gt=0, description="Smallest scale (sigma), m.")
        octaves: int = Field(3, ge=1, le=6, description="Octaves of the scale space.")
        scales_per_octave: int = Field(2, ge=1, le=8, description="Scales per octave.")
        min_contrast: float = Field(0.001, ge=0, description="Minimum |DoG| relative to "
                                    "the largest curvature.")

    def detect(self, points: np.ndarray, normals: np.ndarray, on_model: bool) -> np.ndarray:
        p = self.params
        return kp.sift_keypoints(points, p.min_scale, p.octaves, p.scales_per_octave,
                                 p.min_contrast)

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        """A wavy 12 cm patch as scene and model: the scale space of a whole bin takes
        seconds (every scale smooths the full cloud, 3 sigma up to 19 cm wide)."""
        from cells.models.model import Model
        rng = np.random.default_rng(0)
        xy = rng.uniform(-0.06, 0.06, (500, 2))
        pts = np.column_stack([xy, 0.01 * np.sin(50 * xy[:, 0]) * np.cos(40 * xy[:, 1])])
        nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
        cloud = PointCloud(pts.astype(np.float32), normals=nrm.astype(np.float32))
        return [({}, {"cloud": cloud, "models": ModelSet([Model("patch", pts, nrm)])})]


class DescriptorCell(Cell):
    """Base of descriptor cells: ``describe(points, normals, keypoints, frames)``."""

    abstract = True
    inputs = (Input("features", Features, FEATURES_DOC),
              Input("model_features", dict, MODEL_FEATURES_DOC),
              Input("models", ModelSet, "the models (their feature cache)"))
    outputs = (Output("features", Features, "the scene features with descriptors (K, D) "
                      "and local reference frames (K, 3, 3)"),
               Output("model_features", dict, "model name -> the same for each model"))

    class Params(Params):
        radius: float = Field(0.02, gt=0, description="Support radius, m.")
        lrf_radius: float = Field(0.015, gt=0, description="Radius of the local "
                                  "reference frame (used by Hough grouping), m.")
        min_cos: float = Field(0.3, ge=-1, le=1, description="Support: neighbours whose "
                               "normal is within acos(min_cos) of the keypoint's (a full "
                               "model's far side is never seen with it); -1: all.")
        min_neighbors: int = Field(5, ge=0, description="Keypoints with fewer points "
                                   "within the support radius are dropped, as PCL leaves "
                                   "them undescribed: an isolated point has no shape.")

    def describe(self, f: Features, frames: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._memo: dict[tuple[str, str], dict[str, np.ndarray]] = {}  # model descriptors

    def start(self) -> None:
        self._memo = {}

    def _supported(self, f: Features) -> Features:
        """``f`` without the keypoints that have fewer than ``min_neighbors`` neighbours
        (themselves excluded) within the support radius."""
        if not len(f.keypoints) or self.params.min_neighbors == 0:
            return f
        from scipy.spatial import cKDTree
        counts = cKDTree(f.points).query_ball_point(f.points[f.keypoints],
                                                    self.params.radius, return_length=True)
        keep = counts - 1 >= self.params.min_neighbors
        return f if keep.all() else Features(f.points, f.normals, f.keypoints[keep],
                                              recipe=f.recipe)

    def _run(self, f: Features) -> Features:
        f = self._supported(f)
        frames = (desc.local_frames(f.points, f.keypoints, self.params.lrf_radius, None,
                                    f.normals, self.params.min_cos)
                  if len(f.keypoints) else np.zeros((0, 3, 3)))
        d = self.describe(f, frames) if len(f.keypoints) else np.zeros((0, self.dim),
                                                                      np.float32)
        return Features(f.points, f.normals, f.keypoints, d, frames,
                        {**f.recipe, "descriptor": type(self).name,
                         **{f"d_{k}": v for k, v in self.params.model_dump().items()}})

    def process(self, features: Features, model_features: dict,
                models: ModelSet) -> dict[str, Any]:
        out_models = {}
        for name, f in model_features.items():
            recipe = {**f.recipe, "descriptor": type(self).name,
                      **{f"d_{k}": v for k, v in self.params.model_dump().items()}}

            def compute(f: Features = f) -> dict[str, np.ndarray]:
                done = self._run(f)
                return {"keypoints": done.keypoints, "descriptors": done.descriptors,
                        "frames": done.frames}

            got = models.cached(name, recipe, compute, self._memo)
            out_models[name] = Features(f.points, f.normals, got["keypoints"],
                                        got["descriptors"], got["frames"], recipe)
        return {"features": self._run(features), "model_features": out_models}


class SHOTDescriptors(DescriptorCell):
    """SHOT (352-D): normal-cosine histograms in 32 volumes of a local reference frame."""

    dim = desc.SHOT_DIM

    def describe(self, f: Features, frames: np.ndarray) -> np.ndarray:
        lrf = frames if self.params.lrf_radius == self.params.radius else None
        return desc.shot(f.points, f.normals, f.keypoints, self.params.radius, lrf,
                         self.params.min_cos)[0]


class SpinImageDescriptors(DescriptorCell):
    """Spin images (153-D, image width 8) of neighbours within the support angle."""

    dim = desc.SPIN_DIM

    def describe(self, f: Features, frames: np.ndarray) -> np.ndarray:
        return desc.spin_images(f.points, f.normals, f.keypoints, self.params.radius, 8,
                                self.params.min_cos)


class FPFHDescriptors(DescriptorCell):
    """FPFH (33-D, Open3D)."""

    dim = desc.FPFH_DIM

    def describe(self, f: Features, frames: np.ndarray) -> np.ndarray:
        return desc.fpfh(f.points, f.normals, f.keypoints, self.params.radius)


class PFHDescriptors(DescriptorCell):
    """PFH (125-D): Darboux angles of all neighbour pairs."""

    dim = desc.PFH_DIM

    class Params(DescriptorCell.Params):
        max_neighbors: int = Field(40, ge=5, description="Neighbours per keypoint (pairs "
                                   "grow with its square).")

    def describe(self, f: Features, frames: np.ndarray) -> np.ndarray:
        return desc.pfh(f.points, f.normals, f.keypoints, self.params.radius,
                        self.params.max_neighbors)
