"""Datasets written by ``tools/make_dataset.py`` and read back by the ``dataset`` backend.

Layout of a dataset folder::

    dataset.json            family, seed, count, noise settings, format version
    frames/000000.pcd       organized cloud with rgba and label fields (binary_compressed)
    truth/000000.json       per object: label, model, category, pose (camera frame), visible
                            fraction, pixels; camera pose and intrinsics; timestamp
    scenes/000000.json      the scene description (complete meshes are rebuilt from it)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from cells.errors import DataError
from cells.io.pcd import read_pcd, write_pcd
from cells.sim.meshes import object_mesh
from cells.sim.scene import Scene
from cells.types import GroundTruth, Intrinsics, ObjectTruth, RGBDFrame

FORMAT_VERSION = 1


def write_frame(root: Path, index: int, frame: RGBDFrame, truth: GroundTruth) -> None:
    """Write frame ``index`` (cloud, truth, scene) into dataset folder ``root``."""
    from graphkit.atomic import atomic_write_text
    name = f"{index:06d}"
    write_pcd(root / "frames" / f"{name}.pcd", frame.to_cloud(truth.labels))
    record = {
        "index": index, "timestamp": frame.timestamp,
        "camera_pose": None if frame.pose is None else frame.pose.tolist(),
        "intrinsics": frame.intrinsics.as_dict(),
        "objects": [o.as_dict() for o in truth.objects],
    }
    atomic_write_text(root / "truth" / f"{name}.json", json.dumps(record, indent=1))
    if truth.scene is not None:
        atomic_write_text(root / "scenes" / f"{name}.json", json.dumps(truth.scene))


def write_manifest(root: Path, info: dict[str, Any]) -> None:
    from graphkit.atomic import atomic_write_text
    atomic_write_text(root / "dataset.json",
                      json.dumps({"format": FORMAT_VERSION, **info}, indent=2))


def read_manifest(root: Path) -> dict[str, Any]:
    path = root / "dataset.json"
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"'{root}' is not a dataset folder (no dataset.json; write one "
                        "with tools/make_dataset.py)") from None
    except (OSError, ValueError) as err:
        raise DataError(f"{path}: unreadable ({err})") from err
    if info.get("format") != FORMAT_VERSION:
        raise DataError(f"{path}: format {info.get('format')!r}, this reader reads "
                        f"{FORMAT_VERSION}")
    return info


def read_frame(root: Path, index: int) -> tuple[RGBDFrame, Any, GroundTruth]:
    """Frame ``index`` of a dataset: RGB-D frame, organized cloud, ground truth."""
    name = f"{index:06d}"
    cloud = read_pcd(root / "frames" / f"{name}.pcd")
    truth_path = root / "truth" / f"{name}.json"
    try:
        record = json.loads(truth_path.read_text())
        k = Intrinsics(**record["intrinsics"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise DataError(f"{truth_path}: unreadable ground truth ({err})") from err
    scene_path = root / "scenes" / f"{name}.json"
    scene = Scene.load(scene_path) if scene_path.exists() else None
    meshes = {}
    if scene is not None:
        labels = scene.labels()
        meshes = {labels[o.name]: object_mesh(o) for o in scene.objects}
    objects = [ObjectTruth(o["label"], o["model"], o["category"], np.asarray(o["pose"]),
                           meshes.get(o["label"]), o["visible_fraction"], o["pixels"])
               for o in record["objects"]]
    depth = np.where(cloud.valid_mask(), cloud.points[..., 2], np.nan)
    pose = None if record.get("camera_pose") is None else np.asarray(record["camera_pose"])
    frame = RGBDFrame(depth, k, cloud.colors, pose, float(record.get("timestamp", 0.0)),
                      index)
    truth = GroundTruth(cloud.labels, objects, None,
                        None if scene is None else scene.model_dump(mode="json"))
    return frame, cloud, truth
