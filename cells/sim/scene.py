"""Scene descriptions: a small JSON/YAML document from which a frame is reproduced exactly.

World frame: metres, z up, floor at z = 0. A scene lists solid shapes (box, cylinder,
sphere, or a composite of those) with their world poses, colors and ground-truth role,
and one camera with its pose and intrinsics. The same scene and noise seed always render
the same frame.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pydantic
import yaml
from pydantic import Field

from cells.types import Intrinsics

SCENE_VERSION = 1


class _Model(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")


class Part(_Model):
    """One piece of a shape, placed in the object frame by ``offset`` (4×4): a primitive
    (box, cylinder, sphere) of ``size``, or a triangle ``mesh`` (a CAD part's surface)."""

    kind: Literal["box", "cylinder", "sphere", "mesh"]
    size: list[float] = Field(default_factory=list, description="box: [x, y, z] extents; "
                              "cylinder: [radius, height] (axis z); sphere: [radius]; "
                              "metres; mesh: none")
    offset: list[list[float]] = Field(default_factory=lambda: np.eye(4).tolist())
    vertices: list[list[float]] | None = Field(None, description="mesh: (V, 3) metres")
    triangles: list[list[int]] | None = Field(None, description="mesh: (T, 3) vertex rows")

    @pydantic.model_validator(mode="after")
    def _sizes(self) -> Part:
        if self.kind == "mesh":
            if not self.vertices or not self.triangles:
                raise ValueError("a mesh part needs vertices and triangles")
            if max(max(t) for t in self.triangles) >= len(self.vertices) or \
                    min(min(t) for t in self.triangles) < 0:
                raise ValueError(f"a mesh part's triangles name vertices it does not have "
                                 f"({len(self.vertices)} vertices)")
            return self
        need = {"box": 3, "cylinder": 2, "sphere": 1}[self.kind]
        if len(self.size) != need or min(self.size) <= 0:
            raise ValueError(f"{self.kind} needs {need} positive sizes; got {self.size}")
        return self


class SceneObject(_Model):
    """A rigid object. ``role``: ``support`` (label 1), ``object`` (labels ≥ 2, in order),
    or ``background`` (label 0: floor, walls, table legs)."""

    name: str
    role: Literal["support", "object", "background"] = "object"
    model: str = Field("", description="model id, e.g. 'box', 'bracket_l'")
    category: str = ""
    parts: list[Part]
    pose: list[list[float]] = Field(description="object-to-world 4×4")
    color: list[float] = Field(default_factory=lambda: [0.7, 0.7, 0.7],
                               description="RGB in 0..1")
    reflectance: float = Field(1.0, gt=0, le=1, description="Diffuse infrared "
                               "reflectance (1: matte and light, returns wherever the "
                               "error model does; dark fabric ≈ 0.15: far or oblique "
                               "pixels return nothing)")
    shiny: bool = Field(False, description="Glossy (varnish, glossy plastic): where it "
                        "mirrors the projector straight back (near normal incidence) the "
                        "sensor saturates and returns nothing")

    @property
    def matrix(self) -> np.ndarray:
        return np.asarray(self.pose, dtype=np.float64)


class Camera(_Model):
    """The depth camera: its camera-to-world pose (x right, y down, z forward) and size."""

    pose: list[list[float]]
    width: int = 640
    height: int = 480
    focal: float = Field(580.0, description="focal length in pixels at this width")

    @property
    def matrix(self) -> np.ndarray:
        return np.asarray(self.pose, dtype=np.float64)

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.width, self.height, self.focal, self.focal,
                          (self.width - 1) / 2.0, (self.height - 1) / 2.0)


class Scene(_Model):
    """A whole scene: family and seed it came from, camera, objects."""

    version: int = SCENE_VERSION
    family: str = "custom"
    seed: int = 0
    camera: Camera
    objects: list[SceneObject]
    noise_scale: float = Field(1.0, gt=0, le=10, description="multiplies the Kinect "
                               "noise's sigmas for this scene (a family's randomized "
                               "sensor; 1: the error model as measured)")
    trajectory: list[list[list[float]]] | None = Field(
        None, description="camera-to-world 4×4 poses of a moving camera, one per frame "
        "(frame j uses pose j modulo their number); None: the camera stays put")

    def labels(self) -> dict[str, int]:
        """Ground-truth label of each object name (0 background, 1 support, ≥ 2 objects)."""
        out, nxt = {}, 2
        for o in self.objects:
            if o.role == "object":
                out[o.name] = nxt
                nxt += 1
            else:
                out[o.name] = 1 if o.role == "support" else 0
        return out

    def save(self, path: str | Path) -> Path:
        from graphkit.atomic import atomic_write_text
        path = Path(path)
        data = self.model_dump(mode="json")
        text = (yaml.safe_dump(data, sort_keys=False) if path.suffix in (".yaml", ".yml")
                else json.dumps(data))
        atomic_write_text(path, text)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        from cells.errors import DataError
        path = Path(path)
        try:
            text = path.read_text()
            data = (yaml.safe_load(text) if path.suffix in (".yaml", ".yml")
                    else json.loads(text))
            return cls.model_validate(data)
        except (OSError, ValueError, yaml.YAMLError) as err:
            raise DataError(f"{path}: not a readable scene file ({err})") from err


# -- geometry helpers -----------------------------------------------------------------------

def translation(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def rot_z(angle: float) -> np.ndarray:
    """Rotation about z by ``angle`` radians, as 4×4."""
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def look_at(eye: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world pose of a camera at ``eye`` looking at ``target`` (x right, y down)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along 'up': pick any right vector
        x = np.cross(z, (0.0, 1.0, 0.0))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def box_part(sx: float, sy: float, sz: float, at: Any = (0, 0, 0)) -> Part:
    return Part(kind="box", size=[sx, sy, sz], offset=translation(*at).tolist())


def cylinder_part(r: float, h: float, at: Any = (0, 0, 0)) -> Part:
    return Part(kind="cylinder", size=[r, h], offset=translation(*at).tolist())


def sphere_part(r: float, at: Any = (0, 0, 0)) -> Part:
    return Part(kind="sphere", size=[r], offset=translation(*at).tolist())


def mesh_part(vertices: np.ndarray, triangles: np.ndarray) -> Part:
    """A triangle mesh (V, 3) metres and (T, 3) rows, in the object frame."""
    return Part(kind="mesh", vertices=np.asarray(vertices, float).tolist(),
                triangles=np.asarray(triangles, int).tolist())
